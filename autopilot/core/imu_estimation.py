"""What the estimation part does with an IMU (docs/imu.md): which filter predicts, the disturbance measured rather
than observed, the zero-velocity update on the ground, and the IMU's failure in flight.

A part owned by :mod:`.estimation`, which swaps the filter when :meth:`ImuPrediction.tick` says so and hands the
state over. Nothing here runs before an IMU report arrives: every golden flight and ``vtol-paper`` fly without one.

- Prediction (``ALT_PRED_SRC``): 1 predicts from the accelerometer (:mod:`.imu_filter`) while it is usable
  (:meth:`~autopilot.core.imu_health.ImuMonitor.usable`), 0 from the paper's thrust model.
- On the ground (the landed state's ON_GROUND) the IMU filter fuses a zero climb rate, as EKF3 and EKF2 fuse zero
  velocity while landed: no climb estimate creeping back to zero after a touchdown.
- The disturbance: the accelerometer measures what the thrust model does not explain, so the observer of
  :mod:`.disturbance`, which infers it from the barometer through the model, is not run while predicting from the
  IMU; the controller's feed-forward is the measured one, d = (a_m − b_a) − (T/m − g − B/m·ż), low-passed at
  ``ALT_DOB_W``, limited to ``ALT_DMEAS_MAX`` and held near the ground (where the ground pushes back) as the
  observer is (``ALT_DOB_EN`` 0 cancels neither). Its limit is not the observer's ``ALT_DOB_MAX``: that one guards
  against what the observer may wrongly believe, and a measurement has the IMU's health checks instead; 2 m/s²
  would leave a 3 kg vehicle with k_u 10 % low (3.3 m/s² unexplained) short of its target. The filter needs no
  model correction: it predicts from the measured acceleration itself. A vehicle heavier than ``VEH_MASS`` shows
  as d < 0 from the first thrust of the takeoff. Switching back to the model hands the observer the measured
  value (from ``D_TRUSTED_S`` before, when the accelerometer was found wrong: it was measuring wrong since), and the
  other way the observer's mean.
- The IMU failing in flight (accelerometer or gyro: off, stuck, garbage, wrong) is ArduCopter's EKF failsafe
  (``FS_EKF_ACTION``'s default, land; the EKF failsafe bit): the prediction goes back to the thrust model. An
  accelerometer that failed by its own checks (silent, stuck, out of range) or a failed gyro leaves a sound
  estimate behind, which is kept; one found inconsistent with the barometer has been feeding the filter wrong
  values, so the estimate is given up: the model filter is rebuilt from the IMU filter's state ``D_TRUSTED_S``
  before, predicting from the thrust applied since and fusing the barometer's samples again (EKF3 resets the
  height to the barometer and the vertical velocity to GPS's or zero: with no GPS here, a climb rate of zero while
  the vehicle climbs would soon look like a touchdown to the land detector). It stays on the model until the
  vehicle is on the ground with the IMU usable again.
"""

from __future__ import annotations

import math
from collections import deque

from .disturbance import DisturbanceObserver
from .estimator import AltitudeKF, EstimatorStatus
from .events import Events
from .fusion import AltitudeKF3
from .hotpath import clamp
from .imu_filter import ImuAltitudeKF
from .imu_health import IMU_TIMEOUT_S, ImuMonitor
from .model import VehicleModel
from .records import ImuHealth, ImuSample, Severity

KEEP, TO_IMU, TO_MODEL, GIVE_UP = range(4)  # what tick() asks of the filter (GIVE_UP: to the model, reset to baro)
TOUCHDOWN_M = 1.0  # below this the innovations do not judge the accelerometer (a touchdown's stop, ground effect)
ZV_VAR_M2S2 = 0.01  # the zero-velocity measurement's variance on the ground ((0.1 m/s)²)
HEALTH_EVERY_S = 0.05  # the status record's IMU part is looked at this often (telemetry sends it at a few hertz)
BIAS_STEP_MPS2 = 0.005  # the status record's bias is refreshed when it moved this much (telemetry resolution)
NO_IMU = ImuHealth()
D_EVERY_S, D_TRUSTED_S = 0.1, 1.5  # the measured disturbance kept every D_EVERY_S, for D_TRUSTED_S
TICKS_KEPT = 150  # the ticks kept for a rebuild on the model (D_TRUSTED_S at the default 100 Hz)


class ImuPrediction:
    """Published: :attr:`on` (the filter predicts from the IMU), :attr:`failsafe` (the IMU failed in flight; until
    on the ground with it usable), :attr:`failsafe_now` (this tick), :attr:`heard`."""

    def __init__(self, events: Events, gravity_mps2: float) -> None:
        self._events = events
        self.monitor = ImuMonitor(gravity_mps2)
        self.on = self.failsafe = self.failsafe_now = False
        self.accel_bias_mps2 = 0.0  # the IMU filter's last accelerometer bias (kept across a switch)
        self.d_mps2 = 0.0  # the measured disturbance, filtered
        self._w_rps, self._limit_mps2 = 3.0, 2.0
        self._d_hist: deque[float] = deque(maxlen=round(D_TRUSTED_S / D_EVERY_S))
        self._ticks: deque[tuple[float, float, float, float, float, float]] = deque(maxlen=TICKS_KEPT)
        self._d_since_s = 0.0
        self._was_on_ground = True
        self._health: ImuHealth = NO_IMU
        self._health_due_s = -math.inf
        self.accel_up_mps2 = math.nan  # the monitor's, copied at each report (read twice a tick)
        self._later: tuple | None = None  # the in-air rest of this tick's fused(), for settle()

    @property
    def heard(self) -> bool:
        return self.monitor.heard

    def configure(self, bandwidth_rps: float, limit_mps2: float) -> None:
        """The measured disturbance's low-pass (ALT_DOB_W, the observer's bandwidth) and limit (ALT_DMEAS_MAX)."""
        self._w_rps, self._limit_mps2 = bandwidth_rps, limit_mps2

    # -- the tick ------------------------------------------------------------------------------------
    def tick(self, imu: ImuSample | None, time_s: float, on_ground: bool, predict_from_imu: bool) -> int:
        """This tick's report (None: none) into the monitor; returns what the filter must become (KEEP...)."""
        if self._later is not None:  # a tick that ended without the core's finish (its step failed)
            self.settle()
        mon = self.monitor
        if imu is not None:
            mon.add(imu, time_s, not on_ground)
            self.accel_up_mps2 = mon.accel_up_mps2
        if on_ground and not self._was_on_ground:
            mon.on_ground()  # landed: judged afresh
        self._was_on_ground = on_ground
        # mon.usable(time_s), written out (every tick asks)
        usable = (
            time_s - mon.accel.good_s <= IMU_TIMEOUT_S and not mon.inconsistent and time_s - mon.gyro_s <= IMU_TIMEOUT_S
        )
        self.failsafe_now = False
        if usable and not self.failsafe:  # every tick's case: nothing for the failsafe to do
            want = predict_from_imu
        else:
            want = self._failsafe(usable, on_ground, time_s) and predict_from_imu
        if want == self.on:
            return KEEP
        self.on = want
        self._health_due_s = -math.inf  # the status record's predicting_from_imu changes now
        if want:
            self._events.add(Severity.INFO, "EKF: predicting from the IMU")
            return TO_IMU
        self._events.add(Severity.WARNING, "EKF: predicting from the thrust model")
        return GIVE_UP if mon.inconsistent else TO_MODEL

    def _failsafe(self, usable: bool, on_ground: bool, time_s: float) -> bool:
        """The IMU failing in flight starts the failsafe; usable again on the ground, it ends. Returns whether the
        filter may predict from the IMU (usable, no failsafe)."""
        if not usable and not on_ground and not self.failsafe and self.monitor.accel.present:
            self.failsafe = self.failsafe_now = True
            self._events.add(Severity.CRITICAL, f"EKF Failsafe: IMU {self.monitor.why_not(time_s)}")
        elif self.failsafe and on_ground and usable:
            self.failsafe = False
        return usable and not self.failsafe

    def fused(self, kf: ImuAltitudeKF, baro: EstimatorStatus | None, baro_alt_m: float, u: float, dt_s: float,
              on_ground: bool) -> None:  # fmt: skip
        """After the IMU filter's barometer fusion: zero velocity on the ground; in the air the innovations judge the
        accelerometer, but not within ``TOUCHDOWN_M`` of the ground, where a touchdown stops the vehicle between two
        samples and the barometer reads the ground effect (ArduCopter tells EKF3 a touchdown is expected there)."""
        if on_ground:
            kf.fuse_climb(0.0, ZV_VAR_M2S2)
            self._ticks.clear()
            return
        # What a rebuild on the model would need (see rebuild): the tick's interval, command, the barometer's sample
        # if the filter took it, and the state after it; kept, with what the innovations need, for :meth:`settle`.
        self._later = (dt_s, u, baro_alt_m if baro is not None and baro.accepted else math.nan, kf.x0, kf.x1, kf.x2,
                       baro, kf.x3, kf.aided)  # fmt: skip

    def settle(self) -> None:
        """The rest of :meth:`fused` in the air, which the tick's command does not wait for (the core's ``finish``, or
        anything that reads or resets the innovations' judgement first): the tick kept for a rebuild, and the
        barometer's innovation judging the accelerometer (its verdict acts from the next tick)."""
        later = self._later
        if later is None:
            return
        self._later = None
        dt_s, _u, _z, alt, _climb, _bias, baro, accel_bias, aided = later
        self._ticks.append(later[:6])
        if baro is not None and alt > TOUCHDOWN_M:
            self.monitor.innovation(baro, dt_s, accel_bias, aided)

    def hold_off(self) -> None:
        """The estimator restarted: the innovations judge nothing for a while (the monitor's ``hold_off``), after
        this tick's own are counted."""
        self.settle()
        self.monitor.hold_off()

    def rebuild(self, kf: AltitudeKF) -> float:
        """Give up the IMU filter's estimate: ``kf`` (the model filter it was handed to) restarts from the IMU
        filter's state ``D_TRUSTED_S`` ago, before the accelerometer went wrong, and predicts from the thrust applied
        since (with the disturbance measured then) and fuses the barometer's samples again. Returns the climb rate."""
        ticks = self._ticks
        if not ticks:
            return kf.estimate.climb_mps
        _, _, _, alt, climb, bias = ticks[0]
        if isinstance(kf, AltitudeKF3):
            kf.reset(alt, climb, bias)
        else:
            kf.reset(alt + bias, climb)
        d = self._d_hist[0] if self._d_hist else 0.0
        for dt, u, z, *_ in list(ticks)[1:]:
            kf.predict(dt, u, d)
            if z == z:
                kf.fuse_baro(z)
        ticks.clear()
        return kf.estimate.climb_mps

    def handed_over(self, old: AltitudeKF | ImuAltitudeKF, trusted: bool) -> None:
        """The estimation part replaced the filter ``old``: keep its accelerometer bias for the next switch, unless
        the accelerometer was not ``trusted``."""
        if isinstance(old, ImuAltitudeKF):
            self.accel_bias_mps2 = old.x3 if trusted else 0.0

    def observer_handover(self, dob: DisturbanceObserver | None, trusted: bool, climb_mps: float) -> None:
        """After a switch: to the model, the observer starts from the measured disturbance (from ``D_TRUSTED_S`` ago
        when the accelerometer was not ``trusted``) and the filter's climb rate; to the IMU, the measured one starts
        from the observer's mean."""
        if dob is None:
            return
        if self.on:
            self.d_mps2 = dob.mean_mps2
        else:
            dob.resume(self.d_mps2 if trusted or not self._d_hist else self._d_hist[0], climb_mps)

    # -- the disturbance -----------------------------------------------------------------------------
    def disturbance(self, hold: bool, climb_mps: float, thrust_n: float, dt_s: float, model: VehicleModel,
                    accel_bias_mps2: float) -> float:  # fmt: skip
        """The measured disturbance (m/s², up): what the accelerometer saw beyond the model's prediction for the
        thrust applied over the last interval; held while ``hold``."""
        if not hold:
            inv_m = 1.0 / model.mass_kg
            d = (self.accel_up_mps2 - accel_bias_mps2
                 - (thrust_n * inv_m - model.gravity_mps2 - model.drag_nspm * inv_m * climb_mps))  # fmt: skip
            k = self._w_rps * dt_s
            k = 1.0 if 1.0 < k else k  # min(k, 1.0), written out
            lim = self._limit_mps2
            d = self.d_mps2 + (d - self.d_mps2) * k
            self.d_mps2 = -lim if -lim > d else lim if lim < d else d  # clamp(d, -lim, lim), every tick: written out
        self._d_since_s = self._d_since_s + dt_s
        if self._d_since_s >= D_EVERY_S:
            self._d_since_s = 0.0
            self._d_hist.append(self.d_mps2)
        return self.d_mps2

    def disturbance_reset(self) -> None:
        self.d_mps2 = 0.0
        self._d_hist.clear()

    def shift(self, delta_mps2: float) -> None:
        """The thrust the core reports now explains ``delta_mps2`` less (a learnt hover throttle): the measured
        disturbance takes it over at once, as the observer's does."""
        lim = self._limit_mps2
        self.d_mps2 = clamp(self.d_mps2 + delta_mps2, -lim, lim)

    # -- status --------------------------------------------------------------------------------------
    def health(self, time_s: float, kf: AltitudeKF | ImuAltitudeKF) -> ImuHealth:
        """The status record's IMU part: looked at every ``HEALTH_EVERY_S`` (and when the prediction switches), rebuilt
        when a flag changed or the bias moved by ``BIAS_STEP_MPS2`` (the status record is rebuilt with it)."""
        if not self.monitor.heard:
            return NO_IMU
        if time_s < self._health_due_s:  # (a switch makes it due)
            return self._health
        self._health_due_s = time_s + HEALTH_EVERY_S
        bias = kf.x3 if isinstance(kf, ImuAltitudeKF) else self.accel_bias_mps2
        h = self._health
        flags = self.monitor.health(time_s, self.on, h.accel_bias_mps2)  # with the record's bias: equal unless a flag
        if flags != h:
            h = self._health = flags._replace(accel_bias_mps2=bias)
        elif abs(bias - h.accel_bias_mps2) >= BIAS_STEP_MPS2:
            h = self._health = h._replace(accel_bias_mps2=bias)
        return h

    def prearm_failures(self, time_s: float) -> list[str]:
        return self.monitor.prearm_failures(time_s) if self.monitor.heard else []
