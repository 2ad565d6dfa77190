"""The flight core's records: modes, states, severities, failsafes, and what ``FlightCore.step`` takes and gives.

Per-tick records are NamedTuples (immutable, and cheap to build every tick); the enums use MAVLink's and
ArduCopter's numbers so the shell sends them as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import NamedTuple

from .controller import ControlTerms, Setpoint
from .estimator import Estimate, EstimatorStatus
from .fusion import FusionStatus
from .mission import MissionStatus


class Mode(IntEnum):
    """ArduCopter custom_mode numbers (ArduCopter ``mode.h`` ``Mode::Number``), so pymavlink, MAVProxy and
    QGroundControl show them by name. AUTO flies the stored mission (:mod:`.auto`). TAKEOFF and OFFBOARD are PX4's
    only (its AUTO.TAKEOFF and OFFBOARD): numbers ArduCopter does not use, in no table but PX4's."""

    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17
    TAKEOFF = 100
    OFFBOARD = 101


class FlightState(IntEnum):
    """Values of MAV_LANDED_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Severity(IntEnum):
    """MAV_SEVERITY."""

    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6


class Failsafe(IntFlag):
    """Active failsafes (DESIGN.md section 5): shown as HEARTBEAT ``system_status`` CRITICAL by the shell, but for
    FENCE (ArduCopter's ``any_failsafe_triggered`` leaves the fence out; SYS_STATUS's geofence bit shows it)."""

    NONE = 0
    GCS = 1  # ground-station heartbeats lost (timed by the shell on wall time)
    BARO = 2  # no fresh barometer in flight: dead-reckoning descent
    EKF = 4  # estimator state diverged: reset to the barometer
    BATTERY = 8  # battery low (BATT_LOW_MAH / BATT_LOW_VOLT): BATT_FS_LOW_ACT's action
    FENCE = 16  # an altitude fence breached (autopilot/core/fence.py): FENCE_ACTION's action
    RADIO = 32  # the pilot's stick stream lost (RC_OVERRIDE_TIME, timed by the shell on wall time): FS_THR_ENABLE


# Plain ints for the per-tick checks (IntFlag arithmetic builds enum members, which the tick need not pay for).
FS_GCS, FS_BARO, FS_EKF = int(Failsafe.GCS), int(Failsafe.BARO), int(Failsafe.EKF)
FS_BATT, FS_RADIO, FS_FENCE = int(Failsafe.BATTERY), int(Failsafe.RADIO), int(Failsafe.FENCE)


@dataclass(frozen=True)
class CommandResult:
    ok: bool
    reason: str = ""
    failed: bool = False  # True: accepted but could not be carried out (MAV_RESULT_FAILED), else DENIED


class GpsFix(NamedTuple):
    """One GPS receiver report (HIL_GPS): its time (s), GPS_FIX_TYPE, position (degE7, m AMSL), eph/epv (DOP × 100,
    65535 unknown), satellites."""

    time_s: float
    fix_type: int
    lat_e7: int
    lon_e7: int
    alt_amsl_m: float
    eph: int
    epv: int
    satellites: int


class BatteryReading(NamedTuple):
    """One battery monitor report (BATTERY_STATUS): pack voltage (V), current (A), charge used (mAh), cells."""

    voltage_v: float
    current_a: float
    consumed_mah: float
    cells: int


class BatteryState(NamedTuple):
    """The last battery report with what the core worked out of it: remaining capacity (percent of
    BATT_CAPACITY, 0…100) and the time left at the present current (s, NaN when unknown)."""

    reading: BatteryReading
    remaining_pct: float
    time_left_s: float


class RangeReading(NamedTuple):
    """One downward rangefinder report (DISTANCE_SENSOR): the distance (m; NaN outside the sensor's range) and the
    sensor's range (m)."""

    distance_m: float
    min_m: float
    max_m: float


class ImuSample(NamedTuple):
    """One IMU report (HIL_SENSOR, MAVLink common.xml): body frame FRD as MAVLink's, so a level airframe at rest
    reads zacc = −g; accelerations in m/s², rates in rad/s, the magnetic field in gauss. ``fields`` is HIL_SENSOR's
    ``fields_updated``: bits 0–2 the accelerometer, 3–5 the gyro, 6–8 the magnetometer are fresh in this report (a
    sensor that did not publish has its bits clear and its values NaN)."""

    time_s: float
    xacc: float
    yacc: float
    zacc: float
    xgyro: float
    ygyro: float
    zgyro: float
    xmag: float
    ymag: float
    zmag: float
    fields: int


IMU_ACCEL_BITS, IMU_GYRO_BITS, IMU_MAG_BITS = 0b111, 0b111 << 3, 0b111 << 6  # ImuSample.fields (HIL_SENSOR's)


class ImuHealth(NamedTuple):
    """The IMU as the core judges it (SYS_STATUS's 3D_ACCEL, 3D_GYRO and 3D_MAG bits, the pre-arm checks): each
    sensor heard (``*_present``) and reporting plausible values within its timeout (``*_healthy``); whether the
    filter predicts from the accelerometer now, and its accelerometer bias estimate (m/s², up)."""

    accel_present: bool = False
    accel_healthy: bool = False
    gyro_present: bool = False
    gyro_healthy: bool = False
    mag_present: bool = False
    mag_healthy: bool = False
    predicting_from_imu: bool = False
    accel_bias_mps2: float = 0.0


class CoreInputs(NamedTuple):
    """One tick's sensor input. ``press_hpa`` is NaN when no new barometer sample arrived this tick; ``gps``,
    ``battery``, ``rng`` (the downward rangefinder) and ``imu`` are None on ticks without a new report."""

    time_s: float
    press_hpa: float = math.nan
    temp_c: float = math.nan
    gps: GpsFix | None = None
    battery: BatteryReading | None = None
    rng: RangeReading | None = None
    imu: ImuSample | None = None


class CoreStatus(NamedTuple):
    """What the shell reports about the core beyond the tick's signals (so it never reads core members)."""

    failsafes: Failsafe
    prearm_failures: tuple[str, ...]  # empty when arming is allowed
    baro_zeroed: bool  # the ground reference is known (HEARTBEAT leaves BOOT)
    home_amsl_m: float  # NaN until the barometer is zeroed
    u_max: float  # the largest motor command (thrust limit)
    est_converged: bool  # enough samples fused, and the altitude variance small enough, to arm
    est_rejected: int  # barometer samples rejected by the innovation gate, ever
    gps_fix_type: int = 0  # GPS_FIX_TYPE now: 0 no receiver heard (or timed out), 1 no fix, 3 3D fix
    gps_healthy: bool = False  # a 3D fix, reported within the GPS timeout
    imu: ImuHealth = ImuHealth()  # nothing heard: no IMU


class CoreOutputs(NamedTuple):
    time_s: float
    u: float
    thrust_n: float
    estimate: Estimate
    setpoint: Setpoint
    target_alt_m: float
    terms: ControlTerms | None
    est_status: EstimatorStatus | None
    baro_alt_m: float
    baro_fresh: bool
    mode: Mode
    state: FlightState
    armed: bool
    status: CoreStatus
    gps: GpsFix | None = None  # the last GPS report (None before the first)
    battery: BatteryState | None = None  # the last battery report (None before the first)
    mission: MissionStatus | None = None  # MISSION_CURRENT's content (the same object until it changes)
    fusion: FusionStatus | None = None  # GPS / rangefinder fusion (None until fusing or a rangefinder report)
