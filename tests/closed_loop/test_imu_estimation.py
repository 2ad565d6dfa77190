"""The estimator predicting from the IMU in the closed loop (autopilot/core/imu_estimation.py, docs/imu.md): the
switch, the measured disturbance on a mismatched vehicle, zero velocity on the ground, and each IMU failure in flight
(EKF failsafe: land, disarm, a soft touchdown)."""

import math

import numpy as np
import pytest

from autopilot.core.estimator import AltitudeKF
from autopilot.core.flight import FlightState, Mode
from autopilot.core.imu_filter import ImuAltitudeKF
from autopilot.core.params import ParamSet
from autopilot.core.records import Failsafe
from sim_bridge.batch.closed_loop import ClosedLoop
from sim_bridge.batch.imu_flight import CRITERIA, fly
from sim_bridge.plant.dynamics import PlantParams
from sim_bridge.plant.imu import ImuConfig
from sim_bridge.plant.injection import GARBAGE, OFF, SLOW, STUCK, WRONG

pytestmark = pytest.mark.closed_loop

GYRO, ACCEL, MAG = 0, 1, 2  # MAVLink FAILURE_UNIT_SENSOR_*


def test_without_an_imu_the_model_filter_runs_and_the_status_says_no_imu():
    loop = ClosedLoop()
    loop.run_for(2.0)
    assert type(loop.core.estimation.kf) is AltitudeKF
    imu = loop.core.status().imu
    assert not (imu.accel_present or imu.predicting_from_imu)
    assert not loop.core.prearm_failures()


def test_with_an_imu_the_filter_predicts_from_it_and_reports_it():
    loop = ClosedLoop(imu=ImuConfig(accel_bias_mps2=0.2))
    loop.run_for(20.0)
    assert isinstance(loop.core.estimation.kf, ImuAltitudeKF)
    imu = loop.core.status().imu
    assert imu.accel_present and imu.accel_healthy and imu.gyro_healthy and imu.mag_healthy
    assert imu.predicting_from_imu
    # The bias on z (FRD) reads as less specific force up: the filter's bias (up) is -0.2, learnt at rest.
    assert imu.accel_bias_mps2 == pytest.approx(-0.2, abs=0.05)
    assert not loop.core.prearm_failures()


def test_alt_pred_src_0_keeps_the_paper_model_with_the_imu_healthy():
    loop = ClosedLoop(ParamSet({"ALT_PRED_SRC": 0}), imu=ImuConfig())
    loop.run_for(2.0)
    assert type(loop.core.estimation.kf) is AltitudeKF
    imu = loop.core.status().imu
    assert imu.accel_healthy and not imu.predicting_from_imu


def test_switching_the_prediction_in_flight_hands_the_state_over():
    loop = ClosedLoop(imu=ImuConfig())
    loop.arm_and_takeoff(10.0)
    loop.run_for(20.0)
    before = loop.core.estimate
    loop.core.params.set("ALT_PRED_SRC", 0)
    loop.tick()
    after = loop.core.estimate
    assert type(loop.core.estimation.kf) is AltitudeKF
    assert abs(after.alt_m - before.alt_m) < 0.05 and abs(after.climb_mps - before.climb_mps) < 0.05
    loop.run_for(5.0)
    assert abs(loop.plant.alt_m - 10.0) < 0.3


@pytest.mark.parametrize("mass_kg, ku_n", [(3.0, 27.0), (2.0, 33.0)])
def test_a_mismatched_vehicle_flies_the_demo_with_the_imu_and_not_without(mass_kg, ku_n):
    """The model assumes 2.5 kg and k_u 30 N; the accelerometer measures what it does not explain."""
    with_imu = fly(mass_kg, ku_n, gust_n=-3.0 if mass_kg > 2.5 else 3.0)
    assert with_imu["passed"], with_imu
    without = fly(mass_kg, ku_n, gust_n=-3.0 if mass_kg > 2.5 else 3.0, imu=None)
    assert not without["passed"]
    assert with_imu["overshoot_pct"] <= CRITERIA["overshoot_pct"]


def _land_and_watch(loop: ClosedLoop):
    """Land, and the climb estimate's largest magnitude from 0.5 s after the landed state says ON_GROUND on."""
    assert loop.core.land().ok
    assert loop.run_until(lambda o: o.state == FlightState.ON_GROUND, 60.0)
    loop.run_for(0.5)
    return max(abs(loop.tick().estimate.climb_mps) for _ in range(300))


def test_zero_velocity_on_the_ground_stops_the_climb_estimate_creeping():
    creep = {}
    for name, imu in (("imu", ImuConfig()), ("model", None)):
        loop = ClosedLoop(ParamSet({"DISARM_DELAY": 0.0}), imu=imu)
        loop.arm_and_takeoff(5.0)
        loop.run_for(15.0)
        creep[name] = _land_and_watch(loop)
        texts = [t for _, t in loop.core.drain_events()]
        assert not any("EKF Failsafe" in t for t in texts), (name, texts)  # a touchdown is no IMU failure
    assert creep["imu"] < 0.02, creep
    assert creep["model"] > 2 * creep["imu"], creep


FAILURES = [(ACCEL, t) for t in (OFF, STUCK, GARBAGE, WRONG)] + [(GYRO, t) for t in (OFF, STUCK, GARBAGE, WRONG)]


@pytest.mark.parametrize("unit, failure", FAILURES)
@pytest.mark.parametrize("mass_kg", [2.5, 3.0])
def test_an_imu_failure_in_flight_lands_and_disarms_softly(unit, failure, mass_kg):
    loop = ClosedLoop(plant_params=PlantParams(mass_kg=mass_kg), imu=ImuConfig())
    loop.arm_and_takeoff(10.0)
    loop.run_for(15.0)
    assert loop.core.status().imu.predicting_from_imu
    assert loop.imu is not None
    loop.imu.inject(unit, failure, loop.k)
    assert loop.run_until(lambda o: bool(o.status.failsafes & Failsafe.EKF), 3.0)
    out = loop.last
    assert out is not None and out.mode == Mode.LAND and not out.status.imu.predicting_from_imu
    assert any("EKF Failsafe: IMU" in text for _, text in loop.core.drain_events())
    k_fail = loop.k
    assert loop.run_until(lambda o: not o.armed, 60.0)
    tr = loop.trace.arrays()
    alt, climb = tr["alt"][k_fail:], tr["climb"][k_fail:]
    touchdown = int(np.flatnonzero(alt <= 1e-3)[0])
    assert -climb[touchdown - 1] < 1.0  # no hard touchdown
    # No plunge as it fails: the estimate was kept, or given up for the barometer's, and LAND descends from there
    # (3 s at LAND_SPEED is 1.5 m).
    assert np.min(alt[: round(3.0 / loop.dt_s)]) > 7.8
    assert np.max(-climb[: round(3.0 / loop.dt_s)]) < 1.5
    # On the ground with the IMU still failed, arming is refused in ArduPilot's words.
    assert not loop.core.arm().ok
    words = "Accels not healthy" if unit == ACCEL else "Gyros not healthy"
    assert words in loop.core.prearm_failures()


def test_a_magnetometer_failure_is_reported_and_the_flight_goes_on():
    loop = ClosedLoop(imu=ImuConfig())
    loop.arm_and_takeoff(10.0)
    loop.run_for(15.0)
    assert loop.imu is not None
    loop.imu.inject(MAG, OFF, loop.k)
    loop.run_for(2.0)
    st = loop.core.status()
    assert not st.imu.mag_healthy and st.imu.predicting_from_imu
    assert not st.failsafes & Failsafe.EKF and loop.core.mode == Mode.GUIDED
    assert "Compass not healthy" in loop.core.prearm_failures()


def test_an_accelerometer_off_on_the_ground_refuses_arming_and_recovers():
    loop = ClosedLoop(imu=ImuConfig())
    loop.run_for(3.0)
    assert loop.imu is not None
    loop.imu.inject(ACCEL, OFF, loop.k)
    loop.run_for(0.5)
    assert "Accels not healthy" in loop.core.prearm_failures()
    assert not loop.core.arm().ok
    assert type(loop.core.estimation.kf) is AltitudeKF  # back on the model, no failsafe on the ground
    assert not loop.core.status().failsafes & Failsafe.EKF
    loop.imu.inject(ACCEL, 0, loop.k)
    loop.run_for(0.5)
    assert not loop.core.prearm_failures() and isinstance(loop.core.estimation.kf, ImuAltitudeKF)
    assert math.isfinite(loop.core.estimate.alt_m)


def test_the_measured_disturbance_takes_a_shift_of_the_thrust_model_at_once():
    """A learnt hover throttle (the thrust the core reports explains more) hands its change over, as the observer's
    shift does: the measured disturbance is what the model still leaves out."""
    loop = ClosedLoop(plant_params=PlantParams(mass_kg=3.0), imu=ImuConfig())
    loop.arm_and_takeoff(10.0)
    loop.run_for(15.0)
    imu = loop.core.estimation.imu
    d = imu.d_mps2
    assert d == pytest.approx(-1.96, abs=0.15)  # 2.5 kg model, 3 kg vehicle: g·(1 − 3/2.5)
    imu.shift(1.0)
    assert imu.d_mps2 == pytest.approx(d + 1.0)
    imu.shift(100.0)
    assert imu.d_mps2 == loop.core.params["ALT_DMEAS_MAX"]


@pytest.mark.parametrize("unit", [ACCEL, GYRO, MAG])
def test_a_slow_imu_sensor_is_still_healthy_and_the_flight_goes_on(unit):
    loop = ClosedLoop(imu=ImuConfig())
    loop.arm_and_takeoff(10.0)
    loop.run_for(15.0)
    assert loop.imu is not None
    loop.imu.inject(unit, SLOW, loop.k)
    loop.run_for(10.0)
    st = loop.core.status()
    assert st.imu.predicting_from_imu and not st.failsafes & Failsafe.EKF and loop.core.mode == Mode.GUIDED
    assert st.imu.accel_healthy and st.imu.gyro_healthy and st.imu.mag_healthy
    assert abs(loop.plant.alt_m - 10.0) < 0.3
