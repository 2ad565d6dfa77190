"""Telemetry of the altitude fusion: ESTIMATOR_STATUS (PX4's), EKF_STATUS_REPORT (ArduPilot's) and DISTANCE_SENSOR.

Each function takes the core's outputs (:class:`~autopilot.core.records.CoreOutputs`, its ``fusion`` record) and
gives encode arguments in pymavlink's order, for :class:`.telemetry.Builder`; None when there is nothing to send.

ESTIMATOR_STATUS (MAVLink common.xml, as PX4's ekf2 fills it): ``pos_vert_ratio`` the larger of the barometer's and
the GPS altitude's test ratios, ``hagl_ratio`` the rangefinder's, ``pos_vert_accuracy`` the altitude's one sigma;
flags VELOCITY_VERT and POS_VERT_ABS while the filter is valid, POS_VERT_AGL while the rangefinder is fused,
GPS_GLITCH while the GPS altitude fails its gate. EKF_STATUS_REPORT (ArduPilot's NavEKF3 ``send_status_report``):
the variances are square roots of test ratios (1 at the gate), ``pos_vert_variance`` the height's,
``terrain_alt_variance`` the rangefinder's, with the matching EKF_* flags.

Both carry the horizontal position's flags (:func:`horizontal_flags`): MAVSDK 4.x takes ``is_local_position_ok``
and ``is_global_position_ok`` from EKF_STATUS_REPORT's EKF_POS_HORIZ_REL / EKF_POS_HORIZ_ABS when an ArduPilot
sends it (MAVSDK 3.x from SYS_STATUS's GPS bit), as DroneKit judges a GPS position by the EKF's flags.
"""

from __future__ import annotations

import math

from autopilot.core.records import CoreOutputs
from autopilot.wire import units
from autopilot.wire.dialect import MAV
from autopilot.wire.simlink import RNG_ORIENT_DOWN

from .telemetry_imu import estimator_flags

# The horizontal position's bits, the same in EKF_STATUS_FLAGS and ESTIMATOR_STATUS_FLAGS (common.xml).
HORIZ_REL = MAV.EKF_POS_HORIZ_REL | MAV.EKF_PRED_POS_HORIZ_REL
HORIZ_ABS = MAV.EKF_POS_HORIZ_ABS | MAV.EKF_PRED_POS_HORIZ_ABS


def horizontal_flags(out: CoreOutputs) -> int:
    """The vehicle has no horizontal axis and stays over home: its position relative to home is known while the
    estimate is valid, and its absolute one once the GPS has a 3D fix (the rule of SYS_STATUS's GPS bit, so both
    MAVSDK generations agree)."""
    if not out.estimate.valid:
        return 0
    return HORIZ_REL | (HORIZ_ABS if out.status.gps_healthy else 0)


def _ratio(value: float) -> float:
    return float(value) if math.isfinite(value) else 0.0


def _height_ratio(out: CoreOutputs) -> tuple[float, float, bool, bool]:
    """(height test ratio, rangefinder test ratio, rangefinder fused, GPS glitching) while fusing."""
    f = out.fusion
    assert f is not None
    gps, rng = f.gps, f.rng
    height = max(_ratio(f.baro_test_ratio), _ratio(gps.test_ratio) if gps.healthy else 0.0)
    glitch = gps.on and math.isfinite(gps.test_ratio) and gps.test_ratio > 1.0
    return height, _ratio(rng.test_ratio) if rng.healthy else 0.0, rng.healthy, glitch


def estimator_status(time_s: float, out: CoreOutputs) -> tuple | None:
    """ESTIMATOR_STATUS while fusing; None without fusion (the caller's barometer-only record)."""
    if out.fusion is None or not math.isfinite(out.fusion.bias_m):
        return None  # the barometer-only record (telemetry.py)
    height, hagl, agl, glitch = _height_ratio(out)
    flags = MAV.ESTIMATOR_VELOCITY_VERT | MAV.ESTIMATOR_POS_VERT_ABS if out.estimate.valid else 0
    flags |= horizontal_flags(out) | estimator_flags(out.status.imu)[1]
    if agl:
        flags |= MAV.ESTIMATOR_POS_VERT_AGL
    if glitch:
        flags |= MAV.ESTIMATOR_GPS_GLITCH
    accuracy = math.sqrt(max(out.estimate.var_alt_m2, 0.0))
    return (units.s_to_us(time_s), flags, 0.0, 0.0, height, 0.0, hagl, 0.0, 0.0, accuracy)


def ekf_status_report(out: CoreOutputs) -> tuple | None:
    """EKF_STATUS_REPORT; without fusion, the barometer's test ratio alone."""
    est = out.estimate
    flags = MAV.EKF_VELOCITY_VERT | MAV.EKF_POS_VERT_ABS | horizontal_flags(out) if est.valid else MAV.EKF_UNINITIALIZED
    flags |= estimator_flags(out.status.imu)[0]
    if out.fusion is None or not math.isfinite(out.fusion.bias_m):
        st = out.est_status
        height = _ratio(st.test_ratio) if st is not None else 0.0
        return (flags, 0.0, 0.0, math.sqrt(height), 0.0, 0.0, 0.0)
    height, hagl, agl, glitch = _height_ratio(out)
    if agl:
        flags |= MAV.EKF_POS_VERT_AGL
    if glitch:
        flags |= MAV.EKF_GPS_GLITCHING
    return (flags, 0.0, 0.0, math.sqrt(height), 0.0, math.sqrt(hagl), 0.0)


def distance_sensor(time_s: float, out: CoreOutputs) -> tuple | None:
    """DISTANCE_SENSOR as the vehicle last read it (None before a rangefinder has reported): out of range as
    max_distance + 1 cm (MAVLink common.xml)."""
    f = out.fusion
    if f is None or not f.rng_heard:
        return None
    min_m, max_m = f.rng_min_m, f.rng_max_m
    max_cm = int(round(max_m * 100.0))
    cur_cm = max_cm + 1 if not math.isfinite(f.rng_m) else min(max(int(round(f.rng_m * 100.0)), 0), max_cm)
    return (units.s_to_ms_u32(time_s), int(round(min_m * 100.0)), max_cm, cur_cm, MAV.MAV_DISTANCE_SENSOR_LASER,
            0, RNG_ORIENT_DOWN, 255, 0.0, 0.0, [0.0, 0.0, 0.0, 0.0], 0)  # fmt: skip
