"""The in-process closed loop with an IMU (sim_bridge.batch.closed_loop): the core gets ``CoreInputs.imu`` every
tick from the sim's IMU model, none without one, and the IMU leaves the other sensors' draws as they were."""

import math

import pytest

from autopilot.core.records import ImuSample
from sim_bridge.batch.closed_loop import ClosedLoop, CoreView
from sim_bridge.plant.baro import BaroConfig
from sim_bridge.plant.gps import GpsConfig
from sim_bridge.plant.imu import ImuConfig
from sim_bridge.plant.rangefinder import RangefinderConfig

pytestmark = pytest.mark.closed_loop

G = 9.81


def recording(loop):
    """Every CoreInputs the core is given, with the true acceleration of that tick."""
    seen = []
    step = loop.core.step

    def spy(inp, dt_s):
        seen.append((inp, loop.plant.accel_mps2))
        return step(inp, dt_s)

    loop.core = CoreView(loop.core)
    loop.core.step = spy
    return seen


def test_the_core_gets_the_imu_every_tick_in_flight():
    loop = ClosedLoop(imu=ImuConfig(), baro=BaroConfig(noise_std_m=0.05))
    seen = recording(loop)
    loop.arm_and_takeoff(3.0)
    loop.run_for(8.0)
    assert len(seen) > 800
    for k, (inp, _a) in enumerate(seen):
        assert type(inp.imu) is ImuSample and inp.imu.time_s == inp.time_s == pytest.approx(k * 0.01)
        assert inp.imu.fields == 0b111111111
    errors = [inp.imu.zacc + (a + G) for inp, a in seen]
    assert max(abs(e) for e in errors) < 6 * ImuConfig().accel_noise_mps2  # zacc = -(z'' + g) plus the noise
    assert any(a > 0.5 for _inp, a in seen), "the takeoff accelerates the vehicle"
    assert max(loop.trace.alt) > 2.5


def test_without_an_imu_the_core_gets_none():
    loop = ClosedLoop()
    seen = recording(loop)
    loop.run_for(0.5)
    assert seen and all(inp.imu is None for inp, _a in seen)


def test_the_imu_leaves_the_other_sensors_draws_as_they_were():
    """On the ground (not armed, so the flight cannot differ): the barometer, GPS and rangefinder read the same."""
    sensors = {"gps": GpsConfig(), "rangefinder": RangefinderConfig()}
    runs = []
    for imu in (None, ImuConfig(accel_drift_mps2_rts=0.01, vib_mps2=1.0, vib_freq_hz=90.0)):
        loop = ClosedLoop(seed=5, imu=imu, **sensors)
        seen = recording(loop)
        loop.run_for(3.0)
        runs.append([(i.press_hpa, i.gps, i.rng) for i, _a in seen])
    assert runs[0] == runs[1] and any(g is not None for _p, g, _r in runs[0])


def test_an_injected_accelerometer_failure_reaches_the_core():
    loop = ClosedLoop(imu=ImuConfig())
    seen = recording(loop)
    loop.run_for(0.5)
    loop.imu.inject(1, 1, loop.k)  # FAILURE_UNIT_SENSOR_ACCEL, FAILURE_TYPE_OFF
    loop.run_for(0.5)
    before, after = seen[10][0].imu, seen[-1][0].imu
    assert before.fields == 0b111111111 and after.fields == 0b111111000
    assert math.isnan(after.zacc) and math.isfinite(after.zgyro)
