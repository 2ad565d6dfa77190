"""The IMU's health in the flight core: each sensor (accelerometer, gyro, magnetometer) present and healthy, the
pre-arm checks, and the accelerometer's consistency with the barometer (docs/imu.md).

A part owned by the estimation part (:mod:`.estimation`): ``add(sample, time_s, flying)`` on a tick with a report,
``timeouts(time_s)`` on one without (a vehicle that never heard an IMU pays one comparison), ``innovation`` with
each barometer fusion of the IMU-predicting filter. A sensor is

- present once a report carried its ``fields`` bits (HIL_SENSOR's ``fields_updated``);
- healthy while its last good sample is within ``IMU_TIMEOUT_S`` (OFF: the sensor stops publishing), a sample being
  good when finite and inside the sensor's range (GARBAGE beyond it), ``BAD_SAMPLES`` bad ones in a row failing it;
- stuck (STUCK, or an axis clipped for good) when its three axes repeat exactly for ``STUCK_S`` in flight, judged
  only for a sensor that has varied since it was heard (a noise-free sensor cannot be told from a stuck one; PX4's
  DataValidator counts repeats the same way);
- for the accelerometer, consistent with the barometer: the filter predicting from it must not see the barometer
  rejected for ``INNOV_FAIL_S`` (each pass taking the same time back) unless the streak began with a jump (a
  barometer stepping is the barometer's fault: its test ratio at once over ``STEP_RATIO``, where an accelerometer's
  error grows by integration), and its bias estimate must stay under ``ACC_BIAS_MAX``: WRONG values that still
  look reasonable. An inconsistent accelerometer stays failed until the vehicle is on the ground.

With a single IMU (this vehicle's) there is no second one to vote, as ArduPilot's "Accels inconsistent" check
needs; what is left is what one sensor and the barometer can tell.
"""

from __future__ import annotations

import math

from .records import IMU_ACCEL_BITS, IMU_GYRO_BITS, IMU_MAG_BITS, ImuHealth, ImuSample

IMU_TIMEOUT_S = 0.1  # no good sample for this long: not healthy
BAD_SAMPLES = 5  # this many bad samples in a row: not healthy
STUCK_S = 0.5  # the three axes exactly repeated this long in flight: stuck
ACCEL_RANGE_MPS2 = 16.0 * 9.80665  # a ±16 g accelerometer: beyond it a reading is garbage
GYRO_RANGE_RPS = math.radians(2000.0)  # a ±2000 °/s gyro
MAG_RANGE_GAUSS = 4.0
INNOV_FAIL_S = 0.5  # the barometer rejected this long (net) by the IMU filter: the accelerometer is inconsistent
STEP_RATIO = 4.0  # a rejection streak starting above this test ratio is the barometer stepping
ACC_BIAS_MAX = 1.5  # m/s²: a bias estimate beyond this is not a calibrated accelerometer's


class _Sensor:
    """One sensor's bookkeeping: heard, its last good sample's time and values, repeats, bad samples in a row."""

    def __init__(self, name: str, range_max: float) -> None:
        self.name, self.range_max = name, range_max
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
        if not all(math.isfinite(c) and abs(c) <= lim for c in v):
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


class ImuMonitor:
    """Publishes :attr:`accel_up_mps2` (the last good vertical acceleration, up: −zacc − g; NaN before one)."""

    def __init__(self, gravity_mps2: float) -> None:
        self._g = gravity_mps2
        self.accel = _Sensor("accel", ACCEL_RANGE_MPS2)
        self.gyro = _Sensor("gyro", GYRO_RANGE_RPS)
        self.mag = _Sensor("mag", MAG_RANGE_GAUSS)
        self.accel_up_mps2 = math.nan
        self.heard = False  # any report ever: the core's tick looks here only then
        self._last_s = -math.inf
        self._rejecting_s = 0.0
        self._streak = False
        self.inconsistent = ""  # why the accelerometer disagrees with the barometer ("" it does not)

    def add(self, s: ImuSample, time_s: float, flying: bool) -> None:
        dt = time_s - self._last_s if math.isfinite(self._last_s) else 0.0
        self._last_s, self.heard = time_s, True
        f = s.fields
        if f & IMU_ACCEL_BITS and self.accel.add((s.xacc, s.yacc, s.zacc), time_s, dt, flying):
            self.accel_up_mps2 = -s.zacc - self._g
        if f & IMU_GYRO_BITS:
            self.gyro.add((s.xgyro, s.ygyro, s.zgyro), time_s, dt, flying)
        if f & IMU_MAG_BITS:
            self.mag.add((s.xmag, s.ymag, s.zmag), time_s, dt, False)

    def usable(self, time_s: float) -> bool:
        """The accelerometer may be predicted from: healthy, consistent, and the gyro (if heard) healthy."""
        return (self.accel.healthy(time_s) and not self.inconsistent
                and (not self.gyro.present or self.gyro.healthy(time_s)))  # fmt: skip

    def why_not(self, time_s: float) -> str:
        """Why :meth:`usable` is false, as a STATUSTEXT's words."""
        if self.gyro.present and not self.gyro.healthy(time_s):
            return f"gyro {self.gyro.why(time_s)}"
        return f"accel {self.inconsistent or self.accel.why(time_s)}"

    def innovation(self, test_ratio: float, dt_s: float, bias_mps2: float) -> None:
        """One barometer fusion of the IMU-predicting filter (its test ratio) and its accelerometer bias."""
        if test_ratio > 1.0:
            if not self._rejecting_s:
                self._streak = test_ratio <= STEP_RATIO  # a jump is the barometer's
            self._rejecting_s += dt_s
            if self._streak and self._rejecting_s >= INNOV_FAIL_S:
                self.inconsistent = "inconsistent with baro"
        else:
            self._rejecting_s = max(0.0, self._rejecting_s - dt_s)
        if abs(bias_mps2) > ACC_BIAS_MAX:
            self.inconsistent = "bias beyond limit"

    def on_ground(self) -> None:
        """Landed: the accelerometer is judged afresh."""
        self.inconsistent = ""
        self._rejecting_s = 0.0

    def health(self, time_s: float, predicting: bool, bias_mps2: float) -> ImuHealth:
        a, g, m = self.accel, self.gyro, self.mag
        return ImuHealth(a.present, a.healthy(time_s) and not self.inconsistent, g.present, g.healthy(time_s),
                         m.present, m.healthy(time_s), predicting, bias_mps2)  # fmt: skip

    def prearm_failures(self, time_s: float) -> list[str]:
        """ArduPilot's words (AP_Arming): a sensor heard and not healthy refuses arming."""
        reasons = []
        if self.accel.present and not (self.accel.healthy(time_s) and not self.inconsistent):
            reasons.append("Accels not healthy")
        if self.gyro.present and not self.gyro.healthy(time_s):
            reasons.append("Gyros not healthy")
        if self.mag.present and not self.mag.healthy(time_s):
            reasons.append("Compass not healthy")
        return reasons
