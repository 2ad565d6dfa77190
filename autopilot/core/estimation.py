"""The estimation part of the flight core: the barometer's ground zero, the Kalman filter, the altitude sources
beyond the barometer (GPS, rangefinder: :mod:`.alt_sources`), the disturbance observer and the check that the
filter has not diverged. Sensors in, an :class:`EstimationTick` out, each tick.

It runs in two stages a tick, as the data flows: :meth:`Estimation.update` predicts over the last interval with the
command that was applied and fuses this tick's samples; once the mode and the landed state have decided how the
vehicle flies, :meth:`Estimation.disturbance` advances the observer (which learns nothing near the ground, a fact
known only then) and gives the acceleration the controller cancels.

Divergence (a non-finite state, or an altitude variance far beyond anything fusion allows) resets the filter to
the barometer at once, before the tick's estimate is used; it shows as the EKF failsafe bit
(:attr:`EstimatorHealth.diverged`).

With an IMU heard and ``ALT_PRED_SRC`` 1 the filter predicts from the accelerometer (:mod:`.imu_filter`) while the
IMU is healthy (:mod:`.imu_health`); without one every tick runs as the paper's and the three-state filter did. The
switch and the IMU's failure in flight are :mod:`.imu_estimation`'s (docs/imu.md).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .alt_sources import AltSources
from .baro_alt import BaroZero
from .disturbance import DisturbanceObserver
from .estimator import AltitudeKF, Estimate, EstimatorStatus, KfConfig
from .events import Events
from .fusion import AltitudeKF3, FusionStatus
from .hotpath import new_record
from .imu_estimation import GIVE_UP, ImuPrediction
from .imu_filter import ImuAltitudeKF
from .model import VehicleModel
from .params import ParamSet
from .records import CoreInputs, ImuHealth, Severity

BARO_ZERO_S = 1.0
CONVERGED_FUSIONS = 20
CONVERGED_VAR_M2 = 0.5
EKF_VAR_MAX_M2 = 1e4
GROUND_CONTACT_M = 0.05  # the ground-contact hint: the estimate this close to the ground with the thrust below weight
isfinite = math.isfinite
NAN = math.nan


class EstimatorHealth(NamedTuple):
    """The estimator's part of the status record (the tick's record carries the same fields)."""

    baro_zeroed: bool  # the ground pressure is known
    home_amsl_m: float  # NaN until the barometer is zeroed
    converged: bool  # enough samples fused, and the altitude variance small enough, to arm
    rejected: int  # barometer samples rejected by the innovation gate, ever
    diverged: bool  # the filter diverged and was reset (the EKF failsafe)


class EstimationTick(NamedTuple):
    """One tick of estimation."""

    estimate: Estimate
    status: EstimatorStatus | None  # this tick's barometer fusion (None: no sample)
    baro_alt_m: float  # the barometric altitude above home (NaN: no sample, or still zeroing)
    baro_fresh: bool  # a barometer sample within BARO_TIMEOUT
    ground_held: bool  # on the ground, or resting on it (the ground-contact hint): the filter predicted hover
    baro_zeroed: bool  # as EstimatorHealth's fields
    converged: bool
    rejected: int
    diverged: bool
    reset_to: tuple[float, float] | None  # the barometer came back in its failsafe: the filter restarted here
    height_step_m: float  # a rangefinder reset moved the altitude by this (0.0: none)
    rng_near: bool  # the rangefinder is healthy and in range: LAND may flare
    rng_airborne: bool  # ... and still measures the vehicle above the ground
    fusion: FusionStatus | None  # GPS / rangefinder fusion (None until fusing or a rangefinder report)
    home_amsl_m: float  # the barometer's ground altitude (NaN until zeroed)


class Estimation:
    """Build it from the parameter table and the vehicle model; ``configure`` again when either changes."""

    def __init__(self, events: Events, params: ParamSet, model: VehicleModel) -> None:
        self._events = events
        self._params = params
        self._baro = BaroZero(BARO_ZERO_S)
        self._sources = AltSources(events, params)
        self._model = model
        self.imu = ImuPrediction(events, model.gravity_mps2)  # the IMU's health and the filter it predicts with
        self._read_params(params)
        self.kf = self._new_filter()
        self.dob: DisturbanceObserver | None = None  # the disturbance observer, when ALT_DOB_EN is 1
        self._configure_dob()
        self._baro_time_s = -math.inf
        self._baro_alt_m = math.nan
        self._diverged = False

    # -- configuration -------------------------------------------------------------------------------
    def _read_params(self, p: ParamSet) -> None:
        self._kf_config = KfConfig(q_alt=p["KF_Q_ALT"], q_climb=p["KF_Q_CLIMB"], r_alt=p["KF_R"],
                                   gate_nis=p["KF_GATE"])  # fmt: skip
        self._baro_timeout_s = p["BARO_TIMEOUT"]
        self._imu_noise = (p["KF_ACC_NSE"], p["KF_ABIAS_NSE"])
        self._pred_imu = bool(p["ALT_PRED_SRC"])

    def configure(self, model: VehicleModel) -> None:
        """Re-read the table after a change: noise applies live; a new model or filter kind restarts the filter at
        its estimate, converged."""
        p = self._params
        old_model = self._model
        self._model = model
        self._read_params(p)
        self._sources.configure(p)
        if self.imu.on:
            if self._filter_stale():
                self._handover(self._new_filter(), CONVERGED_FUSIONS)
            else:
                self.kf.set_config(self._kf_config)
        elif model != old_model or self._filter_stale():
            est = self.kf.estimate
            self.kf = self._new_filter()
            self.kf.reset(est.alt_m, est.climb_mps)
            self.kf.fused_count = CONVERGED_FUSIONS
        else:
            self.kf.set_config(self._kf_config)
        self._configure_dob()

    def _new_filter(self) -> AltitudeKF | ImuAltitudeKF:
        """The IMU filter while predicting from the IMU, the paper's two-state filter with every source off, else the
        bias-augmented one."""
        if self.imu.on:
            return ImuAltitudeKF(self._kf_config, *self._imu_noise, q_bias=self._imu_q_bias())
        if not self._sources.fusing:
            return AltitudeKF(self._model, self._kf_config)
        return AltitudeKF3(self._model, self._kf_config, q_bias=self._sources.q_bias)

    def _imu_q_bias(self) -> float:
        """The baro bias's random walk in the IMU filter: none without another height source (see .imu_filter)."""
        return self._sources.q_bias if self._sources.fusing else 0.0

    def _filter_stale(self) -> bool:
        """Whether the filter in use is not the kind (or noise) the sources and the IMU's settings now ask for."""
        kf = self.kf
        if isinstance(kf, ImuAltitudeKF):
            return kf.q_bias != self._imu_q_bias() or (kf.acc_nse_mps2, kf.abias_nse_mps3) != self._imu_noise
        if isinstance(kf, AltitudeKF3):
            return not self._sources.fusing or kf.q_bias != self._sources.q_bias
        return self._sources.fusing

    def _configure_dob(self) -> None:
        p = self._params
        w, limit = p["ALT_DOB_W"], p["ALT_DOB_MAX"]
        self.imu.configure(w, p["ALT_DMEAS_MAX"])
        if not p["ALT_DOB_EN"]:
            self.dob = None
        elif self.dob is None:
            self.dob = DisturbanceObserver(self._model, w, limit)
        else:
            self.dob.configure(self._model, w, limit)

    # -- the tick ------------------------------------------------------------------------------------
    def update(self, inp: CoreInputs, dt_s: float, u: float, on_ground: bool, baro_lost: int) -> EstimationTick:
        """Predict over the last interval with the command ``u`` applied, then fuse this tick's samples (``baro_lost``:
        non-zero while the barometer failsafe is on; a sample ends it)."""
        imu = self.imu
        step_m = 0.0
        if inp.imu is not None or imu.monitor.heard:  # never true without an IMU: the tick is the model filters' own
            switch = imu.tick(inp.imu, inp.time_s, on_ground, self._pred_imu)  # the report into the IMU's monitor
            if switch:  # not KEEP (0)
                step_m = self._imu_switch(switch)
        kf, model, baro = self.kf, self._model, self._baro
        est = kf.estimate
        ground_held = on_ground or (est.alt_m <= GROUND_CONTACT_M and model.thrust_coeff_n * u * u <= model.weight_n)
        ikf: ImuAltitudeKF | None = None  # the IMU filter if it is the one; later: it too, while its prediction waits
        later: ImuAltitudeKF | None = None  # for the barometer's sample (one step with it: predict_fuse_baro)
        if isinstance(kf, ImuAltitudeKF):
            ikf = kf
            if baro_lost or not baro.done:  # a recovery or the zeroing restarts the filter: it predicts first
                kf.predict(dt_s, imu.accel_up_mps2)
            else:
                later = kf
        elif ground_held:
            kf.predict(dt_s, model.u_hover)
        elif self.dob is None:
            kf.predict(dt_s, u)
        else:
            kf.predict(dt_s, u, self.dob.d_mps2)  # the model told of the disturbance it cannot see (see .disturbance)
        time_s, baro_alt = inp.time_s, NAN
        status = reset_to = None
        if isfinite(inp.press_hpa):
            was_zeroed = baro.done
            baro_alt = baro.add(inp.press_hpa, dt_s)
            if not was_zeroed and baro.done:
                self._zeroed()
            if isfinite(baro_alt):
                self._baro_time_s = time_s
                self._baro_alt_m = baro_alt
                if baro_lost:
                    reset_to = self._recovered(baro_alt)
                status = later.predict_fuse_baro(dt_s, imu.accel_up_mps2, baro_alt) if later else kf.fuse_baro(baro_alt)
                if status.reset:
                    self._events.add(Severity.WARNING, "EKF reset to baro after rejections")
        if later is not None and status is None:  # no barometer sample this tick
            later.predict(dt_s, imu.accel_up_mps2)
        if ikf is not None:
            imu.fused(ikf, status, baro_alt, u, dt_s, on_ground)
        sources = self._sources
        if inp.gps is not None or inp.rng is not None or time_s > sources.due_s:
            step_m += sources.fuse(kf, inp, dt_s, status, on_ground)
        fresh = time_s - self._baro_time_s <= self._baro_timeout_s
        est = kf.estimate
        if not (isfinite(est.alt_m) and isfinite(est.climb_mps) and est.var_alt_m2 < EKF_VAR_MAX_M2):
            est = self._diverged_reset(fresh)
        elif self._diverged:
            self._diverged = False
        near, airborne = (sources.rng_near(time_s), sources.rng_airborne(time_s)) if sources.fusing else (False, False)
        converged = kf.fused_count >= CONVERGED_FUSIONS and est.var_alt_m2 <= CONVERGED_VAR_M2
        return new_record(EstimationTick, (est, status, baro_alt, fresh, ground_held, baro.done, converged,
                                           kf.rejected_count, self._diverged or imu.failsafe, reset_to, step_m, near,
                                           airborne, sources.status, baro.ground_amsl_m))  # fmt: skip

    def settle(self) -> None:
        """The tick's rest after its command (the core's ``finish``): the IMU's bookkeeping (.imu_estimation) and the
        IMU filter's covariance (:meth:`ImuAltitudeKF.settle`)."""
        self.imu.settle()
        kf = self.kf
        if isinstance(kf, ImuAltitudeKF):
            kf.settle()

    def _zeroed(self) -> None:
        """The barometer's ground zero is known: the filter starts at the ground."""
        self.kf.reset(0.0)
        self._events.add(Severity.INFO, "Baro zeroed")

    def _imu_switch(self, switch: int) -> float:
        """The IMU's tick changed what the filter predicts from (``switch``, not KEEP): hand the state over (a wrong
        accelerometer's estimate is rebuilt on the thrust model, see .imu_estimation). Returns the height step."""
        est = self.kf.estimate
        trusted = switch != GIVE_UP
        self._handover(self._new_filter(), self.kf.fused_count, trusted)
        kf = self.kf
        if not isinstance(kf, ImuAltitudeKF) and not trusted:
            fused = kf.fused_count
            self.imu.rebuild(kf)
            kf.fused_count = fused
            self._events.add(Severity.WARNING, "EKF: estimate rebuilt on the thrust model")
        self.imu.observer_handover(self.dob, trusted, kf.estimate.climb_mps)
        return kf.estimate.alt_m - est.alt_m if not trusted else 0.0

    def _handover(self, new: AltitudeKF | ImuAltitudeKF, fused: int, trusted: bool = True) -> None:
        """Replace the filter by ``new``, keeping the altitude, climb, baro bias and the accelerometer's bias (the
        one the IMU filter last had), the counters and the aiding flag."""
        old = self.kf
        est = old.estimate
        bias = old.bias_m if isinstance(old, (AltitudeKF3, ImuAltitudeKF)) else 0.0
        if isinstance(new, ImuAltitudeKF):
            new.reset(est.alt_m, est.climb_mps, bias, self.imu.accel_bias_mps2)
        elif isinstance(new, AltitudeKF3):
            new.reset(est.alt_m, est.climb_mps, bias)
        else:
            new.reset(est.alt_m, est.climb_mps)
        new.fused_count, new.rejected_count = fused, old.rejected_count
        if isinstance(new, (AltitudeKF3, ImuAltitudeKF)) and isinstance(old, (AltitudeKF3, ImuAltitudeKF)):
            new.aided = old.aided
        self.kf = new
        self.imu.handed_over(old, trusted)

    def _recovered(self, baro_alt_m: float) -> tuple[float, float]:
        """The barometer is back after its failsafe: restart the filter on it, keeping the climb rate."""
        kf = self.kf
        kf.reset(baro_alt_m, kf.estimate.climb_mps)
        kf.fused_count = 1
        self.imu.hold_off()
        self._events.add(Severity.NOTICE, "Baro recovered: estimator reset")
        return baro_alt_m, kf.estimate.climb_mps

    def _diverged_reset(self, fresh: bool) -> Estimate:
        """Divergence (a non-finite state, an altitude variance far beyond anything fusion allows): reset to the
        barometer (or the ground) and report it once."""
        if not self._diverged:
            self._events.add(Severity.CRITICAL, "Estimator diverged: reset")
        self._diverged = True
        self.imu.hold_off()
        self.kf.reset(self._baro_alt_m if (fresh and isfinite(self._baro_alt_m)) else 0.0)
        return self.kf.estimate

    def disturbance(self, hold: bool, climb_mps: float, baro_alt_m: float, thrust_n: float, dt_s: float) -> float:
        """The observer's estimate for the controller to cancel (m/s², 0 without the observer). ``hold``: near the
        ground, learn nothing; ``baro_alt_m``: the sample the filter accepted this tick (NaN: none); ``thrust_n``:
        the thrust applied over the last interval."""
        dob = self.dob
        if dob is None:
            return 0.0
        kf = self.kf
        if isinstance(kf, ImuAltitudeKF):  # measured, not observed (see .imu_estimation)
            return self.imu.disturbance(hold, climb_mps, thrust_n, dt_s, self._model, kf.x3)
        if hold:
            return dob.hold(climb_mps)
        return dob.update(baro_alt_m, thrust_n, dt_s)

    def disturbance_shift(self, delta_mps2: float) -> None:
        """The thrust the core reports now explains ``delta_mps2`` less (see .hover): what the controller cancels, the
        measured disturbance or the observer's, takes it over."""
        if self.dob is None:
            return
        if isinstance(self.kf, ImuAltitudeKF):
            self.imu.shift(delta_mps2)
        else:
            self.dob.shift(delta_mps2)

    def disturbance_reset(self) -> None:
        """On the ground, motors off or idle: the observer forgets."""
        if self.dob is not None:
            self.dob.reset()
        self.imu.disturbance_reset()

    # -- between ticks -------------------------------------------------------------------------------
    def estimate(self) -> Estimate:
        return self.kf.estimate

    def fusion(self) -> FusionStatus | None:
        return self._sources.status

    def fresh(self, time_s: float) -> bool:
        return time_s - self._baro_time_s <= self._baro_timeout_s

    def aided(self, time_s: float) -> bool:
        """A source other than the barometer is healthy: a lost barometer need not end the flight."""
        return self._sources.aided(time_s)

    def home_amsl_m(self) -> float:
        return self._baro.ground_amsl_m

    def health(self) -> EstimatorHealth:
        """The estimator's health as it is now (between ticks: a command may have reset the filter)."""
        kf, baro = self.kf, self._baro
        converged = kf.fused_count >= CONVERGED_FUSIONS and kf.estimate.var_alt_m2 <= CONVERGED_VAR_M2
        return EstimatorHealth(baro.done, baro.ground_amsl_m, converged, kf.rejected_count,
                               self._diverged or self.imu.failsafe)  # fmt: skip

    def imu_health(self, time_s: float) -> ImuHealth:
        """The IMU's part of the status record (the default record while none was heard)."""
        return self.imu.health(time_s, self.kf)

    def prearm_failures(self, time_s: float) -> list[str]:
        reasons = []
        if not self._baro.done:
            reasons.append("baro not zeroed yet")
        if not self.fresh(time_s):
            reasons.append("baro data stale")
        kf = self.kf
        if kf.fused_count < CONVERGED_FUSIONS or kf.estimate.var_alt_m2 > CONVERGED_VAR_M2:  # NaN: as converged
            reasons.append("estimator not converged")
        return reasons + self.imu.prearm_failures(time_s)

    def restart(self) -> float:
        """A sim restart (time went backwards): the filter restarts at the last barometric altitude (0 without
        one), which is returned; the barometer counts as stale until a new sample."""
        alt = self._baro_alt_m if isfinite(self._baro_alt_m) else 0.0
        self.kf.reset(alt)
        self.imu.hold_off()
        self._baro_time_s = -math.inf
        return alt

    def rezero(self) -> None:
        """Zero the barometer again (on the ground, disarmed); the filter restarts at the ground."""
        self._baro.restart()
        self.kf.reset(0.0)
