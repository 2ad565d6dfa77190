"""The IMU's health in the flight core: each sensor (accelerometer, gyro, magnetometer) present and healthy, the
pre-arm checks, and the accelerometer's consistency with the barometer (docs/imu.md).

A part owned by the estimation part (:mod:`.estimation`): ``add(sample, time_s, flying)`` on a tick with a report,
``timeouts(time_s)`` on one without (a vehicle that never heard an IMU pays one comparison), ``innovation`` with
each barometer fusion of the IMU-predicting filter. A sensor is

- present once a report carried its ``fields`` bits (HIL_SENSOR's ``fields_updated``);
- healthy while its last good sample is within ``IMU_TIMEOUT_S`` (OFF: the sensor stops publishing), a sample being
  good when finite and plausible, ``BAD_SAMPLES`` bad ones in a row failing it (GARBAGE): each axis inside the
  sensor's range, the accelerometer's horizontal axes under ``ACCEL_HORIZ_MAX`` (a near-level airframe's; the
  vertical one takes a touchdown's spike), the gyro's rate changing by less than ``GYRO_JUMP_RPS`` from one judged
  sample to the next (the gyro and the magnetometer are judged on every ``OTHERS_EVERY``-th report: the filter does
  not predict from them);
- stuck (STUCK, or an axis clipped for good) when its three axes repeat exactly for ``STUCK_S`` in flight, judged
  only for a sensor that has varied since it was heard (a noise-free sensor cannot be told from a stuck one; PX4's
  DataValidator counts repeats the same way);
- WRONG (plausible values, not the truth): for the accelerometer, the barometer's innovations through the filter
  predicting from it, averaged over ``INNOV_TAU_S`` (the barometer's noise averages out, an acceleration error
  integrates), must stay under ``INNOV_MEAN_M`` and its bias estimate under ``ACC_BIAS_MAX``; only accepted samples
  count, so a barometer stepping (rejected at once) is not taken for the accelerometer's fault, nor is the filter
  settling after a reset to the barometer (``INNOV_HOLDOFF_S``). While GPS or the rangefinder is fused, their
  faults move the estimate too and show in the barometer's innovations: then only the bias is judged. For the gyro, a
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
OTHERS_EVERY = 4  # the gyro and the magnetometer are judged on every 4th report
OTHERS_BITS = IMU_GYRO_BITS | IMU_MAG_BITS
STUCK_S = 0.5  # the three axes exactly repeated this long in flight: stuck
ACCEL_RANGE_MPS2 = 16.0 * 9.80665  # a ±16 g accelerometer: beyond it a reading is garbage
ACCEL_HORIZ_MAX = 2.0 * 9.80665  # a horizontal specific force this large is no near-level airframe's
GYRO_RANGE_RPS = math.radians(2000.0)  # a ±2000 °/s gyro
GYRO_JUMP_RPS = 10.0  # a rate change this large between two judged samples is no airframe's
MAG_RANGE_GAUSS = 4.0
INNOV_TAU_S = 0.3  # the baro innovations' average, over about this long (a 0.3 m barometer's: 0.04 m sigma)
INNOV_MEAN_M = 0.3  # ... beyond this: the accelerometer is inconsistent with the barometer
INNOV_HOLDOFF_S = 2.0  # after the filter reset to the barometer, its innovations judge nothing for this long
ACC_BIAS_MAX = 1.5  # m/s²: a bias estimate beyond this is not a calibrated accelerometer's
GYRO_MEAN_S = 1.0  # the gyro's rate averaged over about this long
GYRO_STILL_RPS = 0.1  # ... beyond this, with the airframe level, the gyro is wrong
LEVEL_MPS2 = 1.0  # the accelerometer's horizontal axes (averaged) under this: the airframe is level


class _Sensor:
    """One sensor's bookkeeping: heard, its last good sample's time and a key of its values (for repeats), bad
    samples in a row. The caller judges a sample's plausibility (every tick pays for it: written out there)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.present = False
        self.good_s = -math.inf  # the last good sample's time: -inf while failed (fault) or before one
        self.key = math.nan  # a sum of the last good sample's values, weighted: equal when the sample repeats
        self.varied = False
        self.same_s = 0.0
        self.bad = 0
        self.fault = ""  # why it is failed now ("" healthy by its own checks)
        # Present, varied, no bad sample, no repeat, no fault: a new good sample changes no more than key and good_s
        # (ImuMonitor.add writes that case out for the accelerometer).
        self.settled = False

    def add(self, ok: bool, key: float, time_s: float, dt_s: float, flying: bool) -> bool:
        """One reported sample, plausible (``ok``) or not: True if it is good (plausible and not stuck)."""
        if ok and self.settled and key != self.key:  # every tick's case: of what follows, only these two change
            self.key = key
            self.good_s = time_s
            return True
        self.present = True
        if not ok:
            self.settled = False
            self.bad += 1
            if self.bad >= BAD_SAMPLES:
                self.fault, self.good_s = "bad data", -math.inf
            return False
        self.bad = 0
        if key == self.key:
            self.same_s += dt_s
            if flying and self.varied and self.same_s >= STUCK_S:
                self.fault, self.good_s = "stuck", -math.inf
                self.settled = False
                return False
        else:
            if not self.varied:  # (once it has varied, the every-tick path skips this)
                self.varied = self.key == self.key  # not NaN: a sample before this one
            self.same_s = 0.0
            self.key = key
        self.good_s = time_s
        self.fault = ""
        self.settled = self.varied and self.same_s == 0.0
        return True

    def healthy(self, time_s: float) -> bool:
        """Present, not failed and heard from within IMU_TIMEOUT_S: all three are in ``good_s``."""
        return time_s - self.good_s <= IMU_TIMEOUT_S

    def why(self, time_s: float) -> str:
        return self.fault or ("no data" if time_s - self.good_s > IMU_TIMEOUT_S else "")


class ImuMonitor:
    """Publishes :attr:`accel_up_mps2` (the last good vertical acceleration, up: −zacc − g; NaN before one)."""

    def __init__(self, gravity_mps2: float) -> None:
        self._g = gravity_mps2
        self.accel, self.gyro, self.mag = _Sensor("accel"), _Sensor("gyro"), _Sensor("mag")
        self._last_gyro = (0.0, 0.0, 0.0)
        self._n = 0  # reports heard
        self._others_n = self._gyro_n = self._mag_n = 0  # the reports the gyro and the magnetometer are next judged on
        self._others_s = 0.0  # the time the gyro and magnetometer were last judged
        self.accel_up_mps2 = math.nan
        self._last_s = math.inf  # the last report's time (+inf before one)
        self.heard = False  # any report ever: the core's tick looks here only then
        self._innov_m = 0.0  # the baro innovations' average
        self._holdoff_s = 0.0  # after a reset to the barometer, its innovations do not judge the accelerometer
        self._rate = (0.0, 0.0, 0.0)  # the gyro's rates averaged, and the accelerometer's horizontal axes
        self._level_x = self._level_y = 0.0
        self.inconsistent = ""  # why the accelerometer disagrees with the barometer ("" it does not)
        self.gyro_wrong = False
        # usable()'s gyro in one time (its part is time_s − gyro_s ≤ IMU_TIMEOUT_S): the gyro's good_s, −inf while it
        # is wrong, +inf before it is heard (no gyro: nothing to wait for); set where those change (_others, on_ground).
        self.gyro_s = math.inf

    def add(self, s: ImuSample, time_s: float, flying: bool) -> None:
        """One report. Every tick with an IMU runs it, so it is written for the interpreter: the plausibility checks
        written out as ``abs(v) <= limit`` (False for NaN, as a range's comparisons are), the average of the level
        computed only for a good sample (the only one it takes)."""
        last = self._last_s  # +inf until the first report: its interval is 0; a sim restart goes back, 0 too
        dt = time_s - last if time_s > last else 0.0
        self._last_s = time_s
        self.heard = True
        f = s.fields
        n = self._n = self._n + 1
        if n >= self._others_n and f & OTHERS_BITS:  # the first report with them, then OTHERS_EVERY reports on
            self._others(s, f, n, time_s, flying)
        if f & IMU_ACCEL_BITS:
            x, y, z = s.xacc, s.yacc, s.zacc
            ok = abs(x) <= ACCEL_HORIZ_MAX and abs(y) <= ACCEL_HORIZ_MAX and abs(z) <= ACCEL_RANGE_MPS2
            key, acc = x + 3.0 * y + 7.0 * z, self.accel
            if ok and acc.settled and key != acc.key:  # _Sensor.add's every-tick case, written out
                acc.key = key
                acc.good_s = time_s
            elif not acc.add(ok, key, time_s, dt, flying):
                return
            self.accel_up_mps2 = -z - self._g
            k = dt / GYRO_MEAN_S if dt < GYRO_MEAN_S else 1.0
            self._level_x = self._level_x + (x - self._level_x) * k
            self._level_y = self._level_y + (y - self._level_y) * k

    def _others(self, s: ImuSample, f: int, n: int, time_s: float, flying: bool) -> None:
        """The gyro and the magnetometer, each judged on a report carrying it ``OTHERS_EVERY`` reports after its
        last (the filter does not predict from them: their health may lag a few samples, and the tick need not pay
        for every one)."""
        dt = max(time_s - self._others_s, 0.0)
        self._others_s = time_s
        gyro = n >= self._gyro_n and f & IMU_GYRO_BITS  # due and carried
        mag = n >= self._mag_n and f & IMU_MAG_BITS
        if gyro:
            self._gyro_n = n + OTHERS_EVERY
        if mag:
            self._mag_n = n + OTHERS_EVERY
        self._others_n = min(self._gyro_n, self._mag_n)
        if gyro:
            x, y, z = s.xgyro, s.ygyro, s.zgyro
            lx, ly, lz = self._last_gyro
            lim, jump = GYRO_RANGE_RPS, GYRO_JUMP_RPS
            ok = abs(x) <= lim and abs(y) <= lim and abs(z) <= lim
            ok = ok and abs(x - lx) <= jump and abs(y - ly) <= jump and abs(z - lz) <= jump
            self._last_gyro = (x, y, z)  # consecutive samples must agree: garbage's never do, a gyro back does
            if self.gyro.add(ok, x + 3.0 * y + 7.0 * z, time_s, dt, flying):
                self._gyro_still(x, y, z, dt / GYRO_MEAN_S if dt < GYRO_MEAN_S else 1.0, flying)
            self.gyro_s = -math.inf if self.gyro_wrong else self.gyro.good_s
        if mag:
            x, y, z = s.xmag, s.ymag, s.zmag
            lim = MAG_RANGE_GAUSS
            self.mag.add(abs(x) <= lim and abs(y) <= lim and abs(z) <= lim, x + 3.0 * y + 7.0 * z, time_s, dt, False)

    def _gyro_still(self, x: float, y: float, z: float, k: float, flying: bool) -> None:
        """A rate held while the airframe stays level is a rotation that is not happening (see the module doc): in
        flight it fails the gyro until the ground, on the ground for as long as it lasts."""
        rx, ry, rz = self._rate
        rx += (x - rx) * k
        ry += (y - ry) * k
        rz += (z - rz) * k
        self._rate = (rx, ry, rz)
        wrong = (max(abs(rx), abs(ry), abs(rz)) > GYRO_STILL_RPS
                 and max(abs(self._level_x), abs(self._level_y)) < LEVEL_MPS2)  # fmt: skip
        self.gyro_wrong = wrong or (flying and self.gyro_wrong)

    def usable(self, time_s: float) -> bool:
        """The accelerometer may be predicted from: healthy, consistent, and the gyro (if heard) healthy. Every tick
        asks: the accelerometer's ``healthy`` is written out here, the gyro's :meth:`gyro_ok` kept in ``gyro_s``."""
        return (
            time_s - self.accel.good_s <= IMU_TIMEOUT_S
            and not self.inconsistent
            and time_s - self.gyro_s <= IMU_TIMEOUT_S
        )

    def gyro_ok(self, time_s: float) -> bool:
        return self.gyro.healthy(time_s) and not self.gyro_wrong

    def why_not(self, time_s: float) -> str:
        """Why :meth:`usable` is false, as a STATUSTEXT's words."""
        if self.gyro.present and not self.gyro_ok(time_s):
            return f"gyro {self.gyro.why(time_s) or 'inconsistent with accel'}"
        return f"accel {self.inconsistent or self.accel.why(time_s)}"

    def innovation(self, baro: EstimatorStatus, dt_s: float, bias_mps2: float, aided: bool = False) -> None:
        """One barometer fusion of the IMU-predicting filter in flight, and its accelerometer bias. A reset to the
        barometer after its rejections (its fault, or its recovery from one: an accelerometer's error is caught long
        before) restarts the average and holds the judgement off for ``INNOV_HOLDOFF_S``. While ``aided`` (GPS or the
        rangefinder fused) a fault of theirs shows in the barometer's innovations too: only the bias is judged."""
        if baro.reset or aided:
            self._innov_m, self._holdoff_s = 0.0, INNOV_HOLDOFF_S
        if self._holdoff_s > 0.0:
            self._holdoff_s -= dt_s
        elif baro.accepted:
            k = dt_s / INNOV_TAU_S
            m = self._innov_m = self._innov_m + (baro.innovation_m - self._innov_m) * (
                1.0 if 1.0 < k else k
            )  # min(k, 1)
            if abs(m) > INNOV_MEAN_M:
                self.inconsistent = "inconsistent with baro"
        if abs(bias_mps2) > ACC_BIAS_MAX:
            self.inconsistent = "bias beyond limit"

    def hold_off(self) -> None:
        """The estimator was restarted (a sim restart, the barometer back, a divergence): its innovations settle
        first and judge nothing for ``INNOV_HOLDOFF_S``."""
        self._innov_m, self._holdoff_s = 0.0, INNOV_HOLDOFF_S

    def on_ground(self) -> None:
        """Landed: the accelerometer is judged afresh."""
        self.inconsistent = ""
        self.gyro_wrong = False
        self.gyro_s = self.gyro.good_s if self.gyro.present else math.inf
        self._innov_m = 0.0
        self._rate = (0.0, 0.0, 0.0)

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
