"""What MAVSDK's ``health()`` is made of, for both its generations (issue 21, must-show 6): MAVSDK 3.x
(MAVSDK-Python 3.17) takes ``is_global_position_ok`` from SYS_STATUS's GPS bit (present and healthy); the native
MAVSDK 4.x, talking to an ArduPilot, from EKF_STATUS_REPORT's EKF_POS_HORIZ_ABS (``is_local_position_ok`` from
EKF_POS_HORIZ_REL), found by feeding the 4.1.0 binary crafted messages. The vehicle must say the same in both."""

from __future__ import annotations

import pytest

from autopilot.shell.scheduler import LoopStats
from autopilot.shell.telemetry import Builder, Snapshot
from autopilot.wire.dialect import MAV
from sim_bridge.batch.closed_loop import ClosedLoop
from sim_bridge.plant.gps import GpsConfig

pytestmark = pytest.mark.unit


def reports(cl: ClosedLoop) -> tuple[int, int, int]:
    """(SYS_STATUS present & health, EKF_STATUS_REPORT flags, ESTIMATOR_STATUS flags) for the loop's last tick."""
    builder = Builder(1)
    snap = Snapshot(cl.time_s, cl.core.outputs(), None, LoopStats(cl.dt_s))
    sys_status = builder.build("SYS_STATUS", snap)
    ekf = builder.build("EKF_STATUS_REPORT", snap)
    est = builder.build("ESTIMATOR_STATUS", snap)
    return sys_status.onboard_control_sensors_present & sys_status.onboard_control_sensors_health, ekf.flags, est.flags


def mavsdk3_global_ok(sensors: int) -> bool:
    return bool(sensors & MAV.MAV_SYS_STATUS_SENSOR_GPS)


def mavsdk4_position_ok(ekf_flags: int) -> tuple[bool, bool]:
    """(local, global) as MAVSDK 4.1 reads them from an ArduPilot's EKF_STATUS_REPORT."""
    return bool(ekf_flags & (MAV.EKF_POS_HORIZ_REL | MAV.EKF_POS_HORIZ_ABS)), bool(ekf_flags & MAV.EKF_POS_HORIZ_ABS)


def test_with_a_gps_fix_both_mavsdk_generations_see_a_global_position():
    cl = ClosedLoop(gps=GpsConfig(), seed=3)
    assert cl.run_until(lambda o: o.status.gps_healthy and o.estimate.valid, 10.0)
    sensors, ekf, est = reports(cl)
    assert mavsdk3_global_ok(sensors)
    assert mavsdk4_position_ok(ekf) == (True, True)
    assert est & MAV.ESTIMATOR_POS_HORIZ_ABS and est & MAV.ESTIMATOR_PRED_POS_HORIZ_ABS  # ESTIMATOR_STATUS agrees
    assert ekf & MAV.EKF_POS_VERT_ABS and not ekf & MAV.EKF_ATTITUDE  # no IMU: no attitude claimed


def test_without_a_gps_neither_sees_a_global_position_but_the_position_over_home_is_known():
    cl = ClosedLoop(seed=3)
    assert cl.run_until(lambda o: o.estimate.valid, 10.0)
    cl.run_for(1.0)
    sensors, ekf, est = reports(cl)
    assert not mavsdk3_global_ok(sensors)
    assert mavsdk4_position_ok(ekf) == (True, False)
    assert est & MAV.ESTIMATOR_POS_HORIZ_REL and not est & MAV.ESTIMATOR_POS_HORIZ_ABS


def test_no_imu_no_calibration_bits_so_health_all_ok_stays_false():
    cl = ClosedLoop(gps=GpsConfig(), seed=3)
    cl.run_for(3.0)
    sensors, _ekf, _est = reports(cl)
    imu = MAV.MAV_SYS_STATUS_SENSOR_3D_GYRO | MAV.MAV_SYS_STATUS_SENSOR_3D_ACCEL | MAV.MAV_SYS_STATUS_SENSOR_3D_MAG
    assert not sensors & imu  # MAVSDK leaves the three calibrations False until a sensor is present
