"""Telemetry of the IMU: RAW_IMU, SCALED_IMU, VIBRATION, the IMU's part of SYS_STATUS and of the estimator reports.

:class:`ImuMonitor` is fed every IMU report the vehicle receives (:class:`~autopilot.core.records.ImuSample`,
HIL_SENSOR's fields) and keeps what ArduPilot's AP_InertialSensor keeps for telemetry and logs: each sensor's newest
values (a report updates only the sensors its ``fields`` bits name), the vibration levels and the clipping count.
Reports are queued and folded in when a message or log row asks (or when the queue is long), so a tick that sends
none of them pays for one append.

As ArduPilot computes them (AP_InertialSensor::calc_vibration_and_clipping, called for every accelerometer sample):

- vibration: the accelerometer low-passed at 5 Hz (the "vibe floor"), the sample minus that floor squared and
  low-passed at 2 Hz, and the square root of the result: a filtered RMS of the acceleration above the floor, m/s²
  per axis. The filters are first order, alpha = dt / (dt + 1 / (2 pi fc)) (AP_Math's calc_lowpass_alpha_dt); the
  floor starts at the first sample.
- clipping: a sample with any axis beyond the backend's clip limit, 15.5 g of a 16 g range
  (AP_InertialSensor_Backend ``_clip_limit``), counts once; the count only grows.

The messages, with ArduPilot's units (GCS_Common.cpp ``send_raw_imu`` and ``send_scaled_imu``): acceleration in
milli-g of standard gravity (ArduPilot's GRAVITY_MSS, 9.80665 m/s², not the paper's 9.81, so a level airframe at rest
reads about -1000.3 mG), rates in mrad/s, the field in milligauss; body frame FRD as HIL_SENSOR's. RAW_IMU streams in
RAW_SENSORS and VIBRATION in EXTRA3 as in ArduCopter; SCALED_IMU (ArduPilot's first IMU's, requestable) only on
request. None of them is sent before an IMU has been heard. No IMU temperature is reported: 0, MAVLink's "not
provided".

SYS_STATUS (GCS_MAVLINK::update_sensor_status_flags): 3D_ACCEL, 3D_GYRO and 3D_MAG present and enabled once heard,
healthy while the core judges them so (``CoreStatus.imu``); without an IMU the bits stay clear. MAVSDK's
``is_gyrometer/accelerometer/magnetometer_calibration_ok`` are those bits present and healthy (telemetry_impl.cpp
``process_sys_status``, ArduPilot and PX4 alike), QGroundControl's unhealthy sensors are enabled and not healthy.

Estimator flags (:func:`estimator_flags`): EKF_ATTITUDE / ESTIMATOR_ATTITUDE while the accelerometer and the gyro are
healthy (EKF3 reports its attitude valid once tilt-aligned from the accelerometer and propagating on the gyro; this
airframe is level and still, so its attitude is known whenever both are), ESTIMATOR_ACCEL_ERROR while an accelerometer
that was heard is not healthy (PX4's "bad accelerometer data"; EKF_STATUS_REPORT has no such bit). Neither message
has a field for the accelerometer bias: it goes to the onboard log (XKF2.AZ, as EKF3 logs it).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from autopilot.core.records import IMU_ACCEL_BITS, IMU_GYRO_BITS, IMU_MAG_BITS, ImuHealth, ImuSample
from autopilot.wire import units
from autopilot.wire.dialect import MAV

STANDARD_GRAVITY_MPS2 = 9.80665  # ArduPilot's GRAVITY_MSS: the g of milli-g
CLIP_LIMIT_MPS2 = 15.5 * STANDARD_GRAVITY_MPS2  # AP_InertialSensor_Backend's default clip limit (16 g range)
VIBE_FLOOR_HZ, VIBE_HZ = 5.0, 2.0  # AP_INERTIAL_SENSOR_ACCEL_VIBE_FLOOR_FILT_HZ, _VIBE_FILT_HZ
_TAU_FLOOR_S, _TAU_VIBE_S = 1.0 / (2.0 * math.pi * VIBE_FLOOR_HZ), 1.0 / (2.0 * math.pi * VIBE_HZ)
MAX_PENDING = 256  # reports queued before they are folded in anyway
_NAN3 = (math.nan, math.nan, math.nan)

ACCEL_BIT, GYRO_BIT = MAV.MAV_SYS_STATUS_SENSOR_3D_ACCEL, MAV.MAV_SYS_STATUS_SENSOR_3D_GYRO
MAG_BIT = MAV.MAV_SYS_STATUS_SENSOR_3D_MAG


class ImuState(NamedTuple):
    """The IMU as last heard: the time of the newest report (s), each sensor's newest values (body FRD: m/s²,
    rad/s, gauss; NaN until heard), vibration levels (m/s², per axis), the clip count, and the report rate (Hz, 0
    until two reports)."""

    time_s: float
    accel_mps2: tuple[float, float, float]
    gyro_rps: tuple[float, float, float]
    mag_gauss: tuple[float, float, float]
    vibe_mps2: tuple[float, float, float]
    clips: int
    rate_hz: float


class ImuMonitor:
    """Every IMU report in (:meth:`observe`), the IMU as last heard out (:meth:`state`, None before any)."""

    def __init__(self) -> None:
        self._pending: list[ImuSample] = []
        self._seen_s = math.nan  # the newest report observed (a repeat is the same report held, not a new one)
        self._time_s = math.nan
        self._accel, self._gyro, self._mag = _NAN3, _NAN3, _NAN3
        self._floor: tuple[float, float, float] | None = None  # the 5 Hz vibe floor, per axis
        self._vibe_sq = (0.0, 0.0, 0.0)  # the 2 Hz low-pass of the squared difference
        self._accel_t = math.nan  # the last accelerometer sample folded in (its dt)
        self._rate_hz = 0.0
        self.clips = 0
        self._state: ImuState | None = None  # the last state() until a report is folded in

    def observe(self, sample: ImuSample | None) -> None:
        """One tick's report (None: none this tick). Cheap: queued until asked for."""
        if sample is None or sample.time_s == self._seen_s:
            return
        self._seen_s = sample.time_s
        pending = self._pending
        pending.append(sample)
        if len(pending) >= MAX_PENDING:
            self._fold()

    def state(self) -> ImuState | None:
        if self._pending:
            self._fold()
        elif self._state is not None:  # asked again with nothing new (RAW_IMU and the log on one tick)
            return self._state
        if math.isnan(self._time_s):
            return None
        vx, vy, vz = self._vibe_sq
        vibe = (math.sqrt(vx), math.sqrt(vy), math.sqrt(vz))  # each a low-passed square: never negative
        self._state = ImuState(self._time_s, self._accel, self._gyro, self._mag, vibe, self.clips, self._rate_hz)
        return self._state

    def _fold(self) -> None:
        """The queued reports in order: written out per axis, the floor and the vibe's averages in locals across the
        reports (this is the IMU's per-sample work; the last values are taken once, after)."""
        t_last, accel_t, clips = self._time_s, self._accel_t, self.clips
        vx, vy, vz = self._vibe_sq
        first = self._floor is None
        fx, fy, fz = self._floor or _NAN3
        clip, nclip = CLIP_LIMIT_MPS2, -CLIP_LIMIT_MPS2
        dt_was = a_floor = a_vibe = math.nan  # the coefficients for the interval dt_was (the tick's: seldom new)
        rate_hz = self._rate_of(t_last, self._rate_hz)
        pending = self._pending
        for t, ax, ay, az, _gx, _gy, _gz, _mx, _my, _mz, bits in pending:
            if not bits & IMU_ACCEL_BITS:
                continue
            if not (nclip <= ax <= clip and nclip <= ay <= clip and nclip <= az <= clip):  # (a sample's case: no calls)
                if (ax - ax) + (ay - ay) + (az - az) != 0.0:  # NaN or infinite (each difference NaN): not a sample
                    continue
                clips += 1  # finite, and an axis beyond the limit
            if first or not t > accel_t:  # the first sample (or time going back: a restart)
                fx, fy, fz, vx, vy, vz = ax, ay, az, 0.0, 0.0, 0.0
                first = False
            else:
                dt = t - accel_t
                if dt != dt_was:
                    dt_was, a_floor, a_vibe = dt, dt / (dt + _TAU_FLOOR_S), dt / (dt + _TAU_VIBE_S)
                fx += (ax - fx) * a_floor
                fy += (ay - fy) * a_floor
                fz += (az - fz) * a_floor
                dx = ax - fx
                vx += (dx * dx - vx) * a_vibe
                dy = ay - fy
                vy += (dy * dy - vy) * a_vibe
                dz = az - fz
                vz += (dz * dz - vz) * a_vibe
            accel_t = t
        t_last = pending[-1].time_s if pending else t_last  # the newest report, with or without an accelerometer
        self._last_values()
        pending.clear()
        self._time_s, self._accel_t, self.clips, self._rate_hz = t_last, accel_t, clips, rate_hz
        self._floor, self._vibe_sq = (None if first else (fx, fy, fz)), (vx, vy, vz)
        self._state = None

    def _rate_of(self, t_last: float, rate_hz: float) -> float:
        """The report rate from the last queued report later than the one before it (``t_last`` before the first;
        ``rate_hz`` without one): only the last counts, so it is looked for from the end."""
        pending = self._pending
        for i in range(len(pending) - 1, -1, -1):
            t, before = pending[i].time_s, pending[i - 1].time_s if i else t_last
            if t > before:
                return 1.0 / (t - before)
        return rate_hz

    def _last_values(self) -> None:
        """Each sensor's values from the last queued report carrying it (NaN values included, as reported)."""
        need_a = need_g = need_m = True
        for _t, ax, ay, az, gx, gy, gz, mx, my, mz, bits in reversed(self._pending):
            if need_a and bits & IMU_ACCEL_BITS:
                self._accel, need_a = (ax, ay, az), False
            if need_g and bits & IMU_GYRO_BITS:
                self._gyro, need_g = (gx, gy, gz), False
            if need_m and bits & IMU_MAG_BITS:
                self._mag, need_m = (mx, my, mz), False
            if not (need_a or need_g or need_m):
                return


def _i16(v: float) -> int:
    return min(max(int(round(v)), -32768), 32767) if math.isfinite(v) else 0


_MG_PER_MPS2 = 1000.0 / STANDARD_GRAVITY_MPS2


def _scaled(st: ImuState) -> tuple:
    """(xacc, yacc, zacc mG, xgyro, ygyro, zgyro mrad/s, xmag, ymag, zmag mgauss) as int16."""
    (ax, ay, az), (gx, gy, gz), (mx, my, mz) = st.accel_mps2, st.gyro_rps, st.mag_gauss
    k = _MG_PER_MPS2
    return (_i16(ax * k), _i16(ay * k), _i16(az * k), _i16(gx * 1000.0), _i16(gy * 1000.0), _i16(gz * 1000.0),
            _i16(mx * 1000.0), _i16(my * 1000.0), _i16(mz * 1000.0))  # fmt: skip


def raw_imu(time_s: float, st: ImuState | None) -> tuple | None:
    """RAW_IMU (id 0, no temperature)."""
    if st is None:
        return None
    return (units.s_to_us(time_s), *_scaled(st), 0, 0)


def scaled_imu(time_s: float, st: ImuState | None) -> tuple | None:
    """SCALED_IMU (no temperature)."""
    if st is None:
        return None
    return (units.s_to_ms_u32(time_s), *_scaled(st), 0)


def vibration(time_s: float, st: ImuState | None) -> tuple | None:
    """VIBRATION: the levels and the first accelerometer's clip count (there is one)."""
    if st is None:
        return None
    vx, vy, vz = st.vibe_mps2
    return (units.s_to_us(time_s), vx, vy, vz, min(st.clips, 0xFFFFFFFF), 0, 0)


def sensor_bits(imu: ImuHealth) -> tuple[int, int]:
    """(present and enabled, healthy): SYS_STATUS' 3D_ACCEL, 3D_GYRO and 3D_MAG bits."""
    present = (ACCEL_BIT * imu.accel_present) | (GYRO_BIT * imu.gyro_present) | (MAG_BIT * imu.mag_present)
    healthy = (ACCEL_BIT * imu.accel_healthy) | (GYRO_BIT * imu.gyro_healthy) | (MAG_BIT * imu.mag_healthy)
    return present, healthy & present


def estimator_flags(imu: ImuHealth) -> tuple[int, int]:
    """(EKF_STATUS_FLAGS, ESTIMATOR_STATUS_FLAGS) the IMU adds: attitude while the accelerometer and gyro are
    healthy; ESTIMATOR_ACCEL_ERROR while a heard accelerometer is not."""
    attitude = imu.accel_healthy and imu.gyro_healthy
    ekf = MAV.EKF_ATTITUDE if attitude else 0
    est = MAV.ESTIMATOR_ATTITUDE if attitude else 0
    if imu.accel_present and not imu.accel_healthy:
        est |= MAV.ESTIMATOR_ACCEL_ERROR
    return ekf, est
