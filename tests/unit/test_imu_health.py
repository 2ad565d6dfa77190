"""The IMU's health in the core (autopilot/core/imu_health.py): present, healthy, stuck, garbage, wrong."""

import math

import numpy as np
import pytest

from autopilot.core.estimator import EstimatorStatus
from autopilot.core.imu_health import ACC_BIAS_MAX, BAD_SAMPLES, IMU_TIMEOUT_S, INNOV_MEAN_M, STUCK_S, ImuMonitor
from autopilot.core.model import GRAVITY_MPS2
from autopilot.core.records import IMU_ACCEL_BITS, IMU_GYRO_BITS, ImuSample

pytestmark = pytest.mark.unit

DT = 0.01
ALL = 0b111111111


def sample(t, k=0, zacc=None, gyro=(0.0, 0.0, 0.0), fields=ALL, noise=True):
    n = 1e-3 * math.sin(1.3 * k) if noise else 0.0
    z = -GRAVITY_MPS2 + n if zacc is None else zacc
    return ImuSample(t, n, -n, z, gyro[0] + n, gyro[1] - n, gyro[2] + n, 0.2, 0.0, 0.43 + n, fields)


def fed(n=50, flying=False, **kw):
    mon = ImuMonitor(GRAVITY_MPS2)
    for k in range(n):
        mon.add(sample(k * DT, k, **kw), k * DT, flying)
    return mon, n * DT


def test_a_sensor_heard_is_present_and_healthy_and_the_accel_reads_up():
    mon, t = fed(noise=False)
    h = mon.health(t - DT, False, 0.0)
    assert h.accel_present and h.accel_healthy and h.gyro_healthy and h.mag_healthy
    assert mon.accel_up_mps2 == pytest.approx(0.0, abs=1e-12)  # at rest: −zacc − g
    assert mon.usable(t - DT) and not mon.prearm_failures(t - DT)


def test_nothing_heard_is_neither_present_nor_a_prearm_failure():
    mon = ImuMonitor(GRAVITY_MPS2)
    h = mon.health(1.0, False, 0.0)
    assert not (h.accel_present or h.gyro_present or h.mag_present) and not mon.prearm_failures(1.0)


def test_a_silent_sensor_times_out_in_arduPilots_words():
    mon, t = fed()
    late = t + IMU_TIMEOUT_S + DT
    assert not mon.usable(late)
    assert mon.prearm_failures(late) == ["Accels not healthy", "Gyros not healthy", "Compass not healthy"]
    # Only the gyro silent (its bits clear, NaN values): the accelerometer alone is healthy, the IMU not usable.
    mon.add(sample(late, fields=IMU_ACCEL_BITS)._replace(xgyro=math.nan), late, True)
    assert mon.accel.healthy(late) and not mon.usable(late) and mon.why_not(late) == "gyro no data"


def test_garbage_fails_after_a_few_samples_and_is_never_predicted_from():
    mon, t = fed()
    for k in range(BAD_SAMPLES):
        mon.add(sample(t + k * DT)._replace(xacc=30.0), t + k * DT, True)  # 3 g sideways: no level airframe's
        assert mon.accel_up_mps2 == pytest.approx(0.0, abs=0.01)  # the last good sample stays
    assert mon.accel.fault == "bad data"
    mon.add(sample(t, zacc=math.nan), t, True)
    assert not mon.accel.healthy(t)


def test_a_gyro_jumping_is_garbage():
    """The sim's GARBAGE: uniform within the gyro's ±2000 °/s range, so only the jumps give it away."""
    mon, t = fed()
    g = np.random.default_rng(1)
    for k in range(10 * BAD_SAMPLES):
        mon.add(sample(t + k * DT, gyro=tuple(g.uniform(-34.0, 34.0, 3))), t + k * DT, True)
    assert not mon.gyro.healthy(t + 10 * BAD_SAMPLES * DT) and mon.accel.healthy(t + 10 * BAD_SAMPLES * DT)


def test_stuck_is_judged_in_flight_for_a_sensor_that_varied():
    mon, t = fed()
    s = sample(t, 7)
    k = 0
    while k * DT < STUCK_S + DT:
        mon.add(s._replace(time_s=t + k * DT), t + k * DT, True)
        k += 1
    assert mon.accel.fault == "stuck" and not mon.usable(t + k * DT)
    # A noise-free IMU at rest repeats exactly too: not stuck, it never varied.
    quiet, t = fed(n=200, flying=True, noise=False)
    assert quiet.usable(t - DT)


def test_the_accel_is_inconsistent_when_the_baro_innovations_average_away_from_zero():
    mon, t = fed()
    ok = EstimatorStatus(0.1 * INNOV_MEAN_M, 1.0, 0.01, True, 0)
    for _ in range(300):
        mon.innovation(ok, DT, 0.0)
    assert not mon.inconsistent
    drifting = EstimatorStatus(3.0 * INNOV_MEAN_M, 1.0, 0.2, True, 0)
    for _ in range(50):
        mon.innovation(drifting, DT, 0.0)
    assert mon.inconsistent and not mon.usable(t - DT) and "Accels not healthy" in mon.prearm_failures(t - DT)
    mon.on_ground()
    assert not mon.inconsistent


def test_rejected_samples_do_not_blame_the_accel_nor_does_a_small_bias():
    mon, _ = fed()
    step = EstimatorStatus(15.0, 1.0, 9.0, False, 1)  # the barometer stepping 15 m: rejected
    for _ in range(500):
        mon.innovation(step, DT, 0.5 * ACC_BIAS_MAX)
    assert not mon.inconsistent
    mon.innovation(step, DT, 1.1 * ACC_BIAS_MAX)
    assert mon.inconsistent == "bias beyond limit"


def test_a_rate_held_on_a_level_airframe_is_a_wrong_gyro():
    mon, t = fed(n=300, flying=True, gyro=(0.2, 0.2, 0.2))
    assert mon.gyro_wrong and not mon.usable(t - DT)
    assert mon.why_not(t - DT) == "gyro inconsistent with accel"
    fine, t = fed(n=300, flying=True, gyro=(0.02, 0.0, 0.0))
    assert fine.usable(t - DT)


def test_fields_select_the_sensors_a_report_carries():
    mon = ImuMonitor(GRAVITY_MPS2)
    mon.add(sample(0.0, fields=IMU_GYRO_BITS), 0.0, False)
    assert mon.gyro.present and not mon.accel.present and not mon.mag.present


def test_a_reset_to_the_baro_holds_the_judgement_off():
    mon, _ = fed()
    mon.innovation(EstimatorStatus(15.0, 1.0, 9.0, False, 300, reset=True), DT, 0.0)
    settling = EstimatorStatus(3.0 * INNOV_MEAN_M, 1.0, 0.2, True, 300)
    for _ in range(100):
        mon.innovation(settling, DT, 0.0)
    assert not mon.inconsistent
    for _ in range(200):
        mon.innovation(settling, DT, 0.0)
    assert mon.inconsistent


def test_with_another_height_source_fused_only_the_bias_is_judged():
    mon, _ = fed()
    off = EstimatorStatus(3.0 * INNOV_MEAN_M, 1.0, 0.2, True, 0)  # a rangefinder's garbage, fused, shows here
    for _ in range(300):
        mon.innovation(off, DT, 0.0, aided=True)
    assert not mon.inconsistent
    mon.innovation(off, DT, 1.1 * ACC_BIAS_MAX, aided=True)
    assert mon.inconsistent == "bias beyond limit"
