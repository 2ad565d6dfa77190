"""Issue 22 in SITL: each accelerometer and gyro failure injected in flight (MAV_CMD_INJECT_FAILURE) is the EKF
failsafe: the vehicle lands and disarms, and the sim's truth shows no hard touchdown (docs/imu.md, the table of what
the vehicle does for each IMU failure). Lockstep, sim-time waits.

One vehicle per sensor flies four times (OFF, STUCK, GARBAGE, WRONG): take off, inject, land, clear, again."""

import pytest

from .test_failsafes import FAULT_SPEED, climb_to, truth

pytestmark = pytest.mark.sitl

INJECT = 420  # MAV_CMD_INJECT_FAILURE
GYRO, ACCEL = 0, 1  # FAILURE_UNIT_SENSOR_*
OK, OFF, STUCK, GARBAGE, WRONG = range(5)


def touchdowns(rows, after_s):
    """The true sink rate on the last sample in the air before each touchdown after ``after_s``."""
    return [-rows[i - 1][2] for i in range(1, len(rows))
            if rows[i][0] > after_s and rows[i][1] == 0.0 and rows[i - 1][1] > 0.0]  # fmt: skip


@pytest.mark.parametrize("unit, name", [(ACCEL, "accel"), (GYRO, "gyro")])
def test_each_imu_failure_in_flight_lands_and_disarms_softly(sitl_factory, unit, name):
    v = sitl_factory(speed=FAULT_SPEED)
    c = v.client
    c.param_set("SIM_FAIL_EN", 1)
    for kind in (OFF, STUCK, GARBAGE, WRONG):
        climb_to(c, 8.0)
        n_texts = len(c.state.texts)
        c.command(INJECT, unit, kind, 0)
        c.wait(lambda s, n=n_texts: any("EKF Failsafe: IMU" in t for t in s.texts[n:]), vehicle_s=5.0,
               what=f"the EKF failsafe for {name} type {kind}")  # fmt: skip
        c.wait(lambda s: s.mode == "LAND", vehicle_s=2.0, what="LAND")
        c.wait(lambda s: not s.armed, vehicle_s=60.0, what=f"landed and disarmed after {name} type {kind}")
        assert c.state.true_alt_m < 0.05, (name, kind, c.state.texts[n_texts:])
        c.command(INJECT, unit, OK, 0)
        t0 = c.state.time_s
        c.wait(lambda s, t0=t0: s.time_s >= t0 + 2.0, vehicle_s=5.0, what="the IMU back")
    speeds = touchdowns(truth(v), 0.0)
    print(f"\n{name}: touchdown speeds {[round(s, 2) for s in speeds]} m/s")
    assert len(speeds) == 4 and max(speeds) < 1.0, speeds
