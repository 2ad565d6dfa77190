"""The IMU's health in the flight core: each sensor (accelerometer, gyro, magnetometer) present and healthy, the
pre-arm checks, and the accelerometer's consistency with the barometer (docs/imu.md).

A part owned by the estimation part (:mod:`.estimation`): ``add(sample, time_s, flying)`` on a tick with a report,
``timeouts(time_s)`` on one without (a vehicle that never heard an IMU pays one comparison), ``innovation`` with
each barometer fusion of the IMU-predicting filter. A sensor is

- present once a report carried its ``fields`` bits (HIL_SENSOR's ``fields_updated``);
- healthy while its last good sample is within ``IMU_TIMEOUT_S`` (OFF: the sensor stops publishing), a sample being
  good when finite and plausible, ``BAD_SAMPLES`` bad ones in a row failing it (GARBAGE): each axis inside the
  sensor's range, the accelerometer's specific force under ``ACCEL_NORM_MAX`` (twice the thrust limit's 3 g), the
  gyro's rate changing by less than ``GYRO_JUMP_RPS`` from one sample to the next;
- stuck (STUCK, or an axis clipped for good) when its three axes repeat exactly for ``STUCK_S`` in flight, judged
  only for a sensor that has varied since it was heard (a noise-free sensor cannot be told from a stuck one; PX4's
  DataValidator counts repeats the same way);
- WRONG (plausible values, not the truth): for the accelerometer, the barometer's innovations through the filter
  predicting from it, averaged over ``INNOV_TAU_S`` (the barometer's noise averages out, an acceleration error
  integrates), must stay under ``INNOV_MEAN_M`` and its bias estimate under ``ACC_BIAS_MAX``; only accepted samples
  count, so a barometer stepping (rejected at once) is not taken for the accelerometer's fault. For the gyro, a
  rate held over ``GYRO_MEAN_S`` beyond ``GYRO_STILL_RPS`` while the accelerometer reads a level airframe (its
  horizontal axes under ``LEVEL_MPS2``: a real rotation would tilt it) is a rotation that is not happening.
  Failed this way, the sensor stays failed until the vehicle is on the ground.

With a single IMU (this vehicle's) there is no second one to vote, as ArduPilot's "Accels inconsistent" check
needs; what is left is what one sensor and the barometer can tell.
"""

from __future__ import annotations

import math

from .estimator import EstimatorStatus
from .records import IMU_ACCEL_BITS, IMU_GYRO_BITS, IMU_MAG_BITS, ImuHealth, ImuSample

IMU_TIMEOUT_S = 0.1  # no good sample for this long: not healthy
BAD_SAMPLES = 5  # this many bad samples in a row: not healthy
STUCK_S = 0.5  # the three axes exactly repeated this long in flight: stuck
ACCEL_RANGE_MPS2 = 16.0 * 9.80665  # a ±16 g accelerometer: beyond it a reading is garbage
ACCEL_NORM_MAX = 6.0 * 9.80665  # a specific force this large is not this vehicle's (its thrust limit is 3 g)
GYRO_RANGE_RPS = math.radians(2000.0)  # a ±2000 °/s gyro
GYRO_JUMP_RPS = 10.0  # a rate change this large between two samples is no airframe's
MAG_RANGE_GAUSS = 4.0
INNOV_TAU_S = 0.3  # the baro innovations' average, over about this long (a 0.3 m barometer's: 0.04 m sigma)
INNOV_MEAN_M = 0.3  # ... beyond this: the accelerometer is inconsistent with the barometer
ACC_BIAS_MAX = 1.5  # m/s²: a bias estimate beyond this is not a calibrated accelerometer's
GYRO_MEAN_S = 1.0  # the gyro's rate averaged over about this long
GYRO_STILL_RPS = 0.1  # ... beyond this, with the airframe level, the gyro is wrong
LEVEL_MPS2 = 1.0  # the accelerometer's horizontal axes (averaged) under this: the airframe is level


class _Sensor:
    """One sensor's bookkeeping: heard, its last good sample's time and values, repeats, bad samples in a row."""

    def __init__(self, name: str, range_max: float, plausible) -> None:
        self.name, self.range_max, self._plausible = name, range_max, plausible
        self.present = False
        self.good_s = -math.inf
        self.values: tuple[float, float, float] | None = None
        self.varied = False
        self.same_s = 0.0
        self.bad = 0
        self.fault = ""  # why it is failed now ("" healthy by its own checks)

    def add(self, v: tuple[float, float, float], time_s: float, dt_s: float, flying: bool) -> bool:
        """One reported sample: True if it is good (finite, in range, not stuck)."""
        self.present = True
        lim = self.range_max
        if not (all(math.isfinite(c) and abs(c) <= lim for c in v) and self._plausible(v, self.values)):
            self.bad += 1
            if self.bad >= BAD_SAMPLES:
                self.fault = "bad data"
            return False
        self.bad = 0
        if v == self.values:
            self.same_s += dt_s
            if flying and self.varied and self.same_s >= STUCK_S:
                self.fault = "stuck"
                return False
        else:
            self.varied = self.varied or self.values is not None
            self.same_s = 0.0
            self.values = v
        self.good_s = time_s
        self.fault = ""
        return True

    def healthy(self, time_s: float) -> bool:
        return self.present and not self.fault and time_s - self.good_s <= IMU_TIMEOUT_S

    def why(self, time_s: float) -> str:
        return self.fault or ("no data" if time_s - self.good_s > IMU_TIMEOUT_S else "")


def _accel_plausible(v: tuple[float, float, float], _last) -> bool:
    return v[0] * v[0] + v[1] * v[1] + v[2] * v[2] <= ACCEL_NORM_MAX * ACCEL_NORM_MAX


def _gyro_plausible(v: tuple[float, float, float], last: tuple[float, float, float] | None) -> bool:
    return last is None or max(abs(v[0] - last[0]), abs(v[1] - last[1]), abs(v[2] - last[2])) <= GYRO_JUMP_RPS


def _any(_v, _last) -> bool:
    return True


class ImuMonitor:
    """Publishes :attr:`accel_up_mps2` (the last good vertical acceleration, up: −zacc − g; NaN before one)."""

    def __init__(self, gravity_mps2: float) -> None:
        self._g = gravity_mps2
        self.accel = _Sensor("accel", ACCEL_RANGE_MPS2, _accel_plausible)
        self.gyro = _Sensor("gyro", GYRO_RANGE_RPS, _gyro_plausible)
        self.mag = _Sensor("mag", MAG_RANGE_GAUSS, _any)
        self.accel_up_mps2 = math.nan
        self.heard = False  # any report ever: the core's tick looks here only then
        self._last_s = -math.inf
        self._innov_m = 0.0  # the baro innovations' average
        self._rate = [0.0, 0.0, 0.0]  # the gyro's rates averaged, and the accelerometer's horizontal axes
        self._level = [0.0, 0.0]
        self.inconsistent = ""  # why the accelerometer disagrees with the barometer ("" it does not)
        self.gyro_wrong = False

    def add(self, s: ImuSample, time_s: float, flying: bool) -> None:
        dt = time_s - self._last_s if math.isfinite(self._last_s) else 0.0
        self._last_s, self.heard = time_s, True
        f = s.fields
        if f & IMU_ACCEL_BITS and self.accel.add((s.xacc, s.yacc, s.zacc), time_s, dt, flying):
            self.accel_up_mps2 = -s.zacc - self._g
            k = min(dt / GYRO_MEAN_S, 1.0)
            lv = self._level
            lv[0] += (s.xacc - lv[0]) * k
            lv[1] += (s.yacc - lv[1]) * k
        if f & IMU_GYRO_BITS and self.gyro.add((s.xgyro, s.ygyro, s.zgyro), time_s, dt, flying):
            self._gyro_still(s, dt)
        if f & IMU_MAG_BITS:
            self.mag.add((s.xmag, s.ymag, s.zmag), time_s, dt, False)

    def _gyro_still(self, s: ImuSample, dt_s: float) -> None:
        """A rate held while the airframe stays level is a rotation that is not happening (see the module doc)."""
        k = min(dt_s / GYRO_MEAN_S, 1.0)
        r = self._rate
        r[0] += (s.xgyro - r[0]) * k
        r[1] += (s.ygyro - r[1]) * k
        r[2] += (s.zgyro - r[2]) * k
        level = max(abs(self._level[0]), abs(self._level[1])) < LEVEL_MPS2
        if level and max(abs(r[0]), abs(r[1]), abs(r[2])) > GYRO_STILL_RPS:
            self.gyro_wrong = True

    def usable(self, time_s: float) -> bool:
        """The accelerometer may be predicted from: healthy, consistent, and the gyro (if heard) healthy."""
        return self.accel.healthy(time_s) and not self.inconsistent and (not self.gyro.present or self.gyro_ok(time_s))

    def gyro_ok(self, time_s: float) -> bool:
        return self.gyro.healthy(time_s) and not self.gyro_wrong

    def why_not(self, time_s: float) -> str:
        """Why :meth:`usable` is false, as a STATUSTEXT's words."""
        if self.gyro.present and not self.gyro_ok(time_s):
            return f"gyro {self.gyro.why(time_s) or 'inconsistent with accel'}"
        return f"accel {self.inconsistent or self.accel.why(time_s)}"

    def innovation(self, baro: EstimatorStatus, dt_s: float, bias_mps2: float) -> None:
        """One barometer fusion of the IMU-predicting filter in flight, and its accelerometer bias."""
        if baro.accepted:
            m = self._innov_m = self._innov_m + (baro.innovation_m - self._innov_m) * min(dt_s / INNOV_TAU_S, 1.0)
            if abs(m) > INNOV_MEAN_M:
                self.inconsistent = "inconsistent with baro"
        if abs(bias_mps2) > ACC_BIAS_MAX:
            self.inconsistent = "bias beyond limit"

    def on_ground(self) -> None:
        """Landed: the accelerometer is judged afresh."""
        self.inconsistent = ""
        self.gyro_wrong = False
        self._innov_m = 0.0
        self._rate[:] = (0.0, 0.0, 0.0)

    def health(self, time_s: float, predicting: bool, bias_mps2: float) -> ImuHealth:
        a, g, m = self.accel, self.gyro, self.mag
        return ImuHealth(a.present, a.healthy(time_s) and not self.inconsistent, g.present, self.gyro_ok(time_s),
                         m.present, m.healthy(time_s), predicting, bias_mps2)  # fmt: skip

    def prearm_failures(self, time_s: float) -> list[str]:
        """ArduPilot's words (AP_Arming): a sensor heard and not healthy refuses arming."""
        reasons = []
        if self.accel.present and not (self.accel.healthy(time_s) and not self.inconsistent):
            reasons.append("Accels not healthy")
        if self.gyro.present and not self.gyro_ok(time_s):
            reasons.append("Gyros not healthy")
        if self.mag.present and not self.mag.healthy(time_s):
            reasons.append("Compass not healthy")
        return reasons
