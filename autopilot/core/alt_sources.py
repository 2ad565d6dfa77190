"""Altitude sources beyond the barometer in the flight core: GPS altitude and the downward rangefinder.

Owned by the estimation part (:mod:`.estimation`), which hands it the filter to fuse into. With ``ALT_SRC_GPS`` and
``ALT_SRC_RNG`` both 0 the core runs the paper's two-state filter and nothing here runs in the tick; with either on
it runs the bias-augmented filter of :mod:`.fusion` (or, predicting from the IMU, :mod:`.imu_filter`'s, which has
the same measurements) and fuses each source with its own noise, gate and counters.

Source management, after PX4's ekf2 aiding sources and ArduPilot's EKF3 height-source selection:

- GPS altitude is measured from an origin: the mean of the fixes' altitude over every fix on the ground, where the
  vehicle is at home's height (at least ``ORIGIN_FIXES``; in the air, less the estimate, if the vehicle leaves
  sooner), so that one fix's error does not offset the flight; a fix is fused against the state ``ALT_GPS_DELAY`` ago.
- The rangefinder measures height above flat ground at home (its reading less ``ALT_RNG_GNDCLR``, what it reads
  when landed). When it comes into range after being out of it for ``RNG_REENTRY_S`` and its reading is outside
  its gate in its own noise (innovation² > ALT_RNG_GATE · ALT_RNG_NOISE², whatever the filter's uncertainty), the
  altitude is reset to its reading (the bias takes the difference, so the barometer's prediction does not jump)
  and the step is returned, for the core to move the reference by it, so the vehicle does not jump either
  (ArduCopter moves its position target on an EKF height reset).
- A source silent for ``SRC_TIMEOUT_S`` (no 3D fix, no rangefinder message), or failing its gate for
  ``REJECT_DROP_S`` (each pass taking back ``REJECT_FORGIVE`` failures), is dropped with a STATUSTEXT; a dropped
  source is still tested and comes back after passing its gate for ``RECOVER_S``. The rangefinder's sample right
  after a rejection is only tested, not fused: garbage now and then lands inside its gate, and at its small noise
  one such sample would move the altitude by most of its innovation, an error the barometer cannot see once the
  rangefinder is dropped. ``RNG_STALE_REPEATS`` readings in a row equal to the one before, over at least
  ``RNG_STALE_S`` (a sensor sent faster than it measures repeats itself), in the air, are a stuck rangefinder
  (PX4's DataValidator counts repeats the same way): it is dropped with a STATUSTEXT, since a frozen altitude
  leaves the controller pushing on an error it can never close, the vehicle drifting away while the baro bias
  takes the difference. While any source is healthy, a lost barometer does not start the dead-reckoning descent:
  the vehicle keeps flying on what remains. All lost: the existing dead-reckoning descent.
- With the rangefinder healthy (:meth:`AltSources.rng_near`), LAND flares (:mod:`.landed`); and while it measures
  more than ``AIRBORNE_M`` (:meth:`AltSources.rng_airborne`) the land detector sees the vehicle descending (PX4's
  land detector likewise asks the distance sensor whether it is close to the ground), so a slow flare cannot look
  like a touchdown.
"""

from __future__ import annotations

import math

from .estimator import AltitudeKF, EstimatorStatus
from .events import Events
from .fusion import AltitudeKF3, FusionStatus, HeightGate, SourceStatus
from .gps import FIX_3D
from .imu_filter import ImuAltitudeKF
from .params import ParamSet
from .records import CoreInputs, RangeReading, Severity

SRC_TIMEOUT_S = 1.0
REJECT_DROP_S = 3.0
REJECT_FORGIVE = 1.0
RECOVER_S = 1.0
RNG_REENTRY_S = 0.5
RNG_STALE_REPEATS, RNG_STALE_S = 20, 1.0  # readings in a row equal to the one before, over this long: stuck
ORIGIN_FUSIONS = 20  # baro samples fused before the GPS origin is taken (the filter's convergence)
ORIGIN_FIXES = 25  # fixes averaged into the origin at least (5 s at 5 Hz)
HeightFilter = AltitudeKF3 | ImuAltitudeKF  # the filters with a baro bias, fusing GPS and the rangefinder
AIRBORNE_M = 0.03  # the rangefinder's height above which the land detector is told the vehicle still descends


class _Source:
    """The bookkeeping of one source: when it was last heard, how long it has been rejected or passing."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.on = False
        self.dropped = False
        self.heard_s = -math.inf  # the last report (the timeout)
        self.valid_s = -math.inf  # the last usable measurement (a 3D fix, a distance in range)
        self.fused = 0
        self.rejected = 0
        self.rejecting_s = 0.0
        self.passing_s = 0.0
        self.last: EstimatorStatus | None = None

    def healthy(self, time_s: float) -> bool:
        return self.on and not self.dropped and time_s - self.valid_s <= SRC_TIMEOUT_S

    def status(self, time_s: float) -> SourceStatus:
        st = self.last
        if st is None:
            return SourceStatus(self.on, self.healthy(time_s), self.fused, self.rejected, math.nan, math.nan, math.nan)
        return SourceStatus(self.on, self.healthy(time_s), self.fused, self.rejected, st.innovation_m,
                            st.innovation_var_m2, st.test_ratio)  # fmt: skip

    @property
    def passed_last(self) -> bool:
        """The last sample tested passed its gate (or none was tested yet)."""
        return self.last is None or self.last.test_ratio <= 1.0

    def record(self, st: EstimatorStatus, interval_s: float) -> str | None:
        """Count one tested sample; the STATUSTEXT to send when the source is dropped or restored."""
        self.last = st
        if st.test_ratio <= 1.0:
            # A pass takes back REJECT_FORGIVE rejections' worth: a source that mostly fails (garbage now and then
            # landing inside the gate) is still dropped; one that rarely fails never is.
            self.rejecting_s = max(0.0, self.rejecting_s - REJECT_FORGIVE * interval_s)
            if self.dropped:
                self.passing_s += interval_s
                if self.passing_s >= RECOVER_S:
                    self.dropped = False
                    return f"EKF: {self.name} restored"
            elif st.accepted:
                self.fused += 1
            return None
        self.rejected += 1
        self.passing_s = 0.0
        self.rejecting_s += interval_s
        if not self.dropped and self.rejecting_s >= REJECT_DROP_S:
            self.dropped = True
            return f"EKF: {self.name} dropped: innovations fail gate"
        return None

    def stuck(self, for_s: float) -> str | None:
        """The source repeats its reading: dropped as a gate failure is (it comes back the same way, once its
        readings move again and pass); the STATUSTEXT the first time."""
        self.passing_s = 0.0
        if self.dropped:
            return None
        self.dropped = True
        return f"EKF: {self.name} stuck: the same reading for {for_s:g} s"


class AltSources:
    """GPS altitude and the rangefinder: ``configure(params)``, then ``fuse(...)`` on a tick with a report or past
    :attr:`due_s`. Published for the owner: :attr:`fusing`, :attr:`q_bias`, :attr:`due_s`, :attr:`status`."""

    def __init__(self, events: Events, params: ParamSet) -> None:
        self._events = events
        self.src_gps = _Source("GPS alt")
        self.src_rng = _Source("rangefinder")
        self._gps_origin_m = math.nan
        self._origin_sum_m, self._origin_n = 0.0, 0
        self._rng_in_range_s = -math.inf  # vehicle time of the last in-range reading
        self._rng_m = math.nan  # the last rangefinder distance fused (m; NaN: out of range)
        self._rng_repeats = 0  # readings in a row equal to the one before (in the air)...
        self._rng_same_s = -math.inf  # ... since this vehicle time
        self._rng: RangeReading | None = None  # the last rangefinder report
        self._baro_ratio = math.nan
        self.status: FusionStatus | None = None
        self.configure(params)  # also due_s: the tick looks at the sources on a report or past it

    def configure(self, p: ParamSet) -> None:
        """Read the sources' parameters (called with the rest when the table changes)."""
        self.src_gps.on, self.src_rng.on = bool(p["ALT_SRC_GPS"]), bool(p["ALT_SRC_RNG"])
        self.fusing = self.src_gps.on or self.src_rng.on
        self.due_s = -math.inf  # look again at the next tick
        self._gps_gate = HeightGate(p["ALT_GPS_NOISE"] ** 2, p["ALT_GPS_GATE"])
        self._rng_gate = HeightGate(p["ALT_RNG_NOISE"] ** 2, p["ALT_RNG_GATE"])
        self._gps_delay_s = p["ALT_GPS_DELAY"] / 1000.0
        self._rng_clear_m = p["ALT_RNG_GNDCLR"]
        self.q_bias = p["KF_Q_BIAS"]

    def aided(self, time_s: float) -> bool:
        """A source other than the barometer is healthy: a lost barometer need not end the flight."""
        return self.fusing and (self.src_gps.healthy(time_s) or self.src_rng.healthy(time_s))

    def fuse(
        self, kf: AltitudeKF | HeightFilter, inp: CoreInputs, dt_s: float, baro: EstimatorStatus | None, on_ground: bool
    ) -> float:
        """A tick's GPS and rangefinder reports into the filter (while fusing; without fusion only a rangefinder
        report is kept, for DISTANCE_SENSOR); ``on_ground``: the vehicle is landed (the GPS origin is taken there).
        Returns the height step of a rangefinder reset (0.0 without one), for the reference to follow."""
        t = inp.time_s
        rng = inp.rng
        if rng is not None:
            self._rng = rng
        if not (isinstance(kf, AltitudeKF3) or (self.fusing and isinstance(kf, ImuAltitudeKF))):
            self.due_s = math.inf  # nothing times out: only a report calls again
            if rng is not None:
                self.status = self._fusion_record(math.nan, math.nan, t)
            return 0.0
        if baro is not None:
            self._baro_ratio = baro.test_ratio
        changed = False
        step_m = 0.0
        gps = inp.gps
        if gps is not None and self.src_gps.on and gps.fix_type >= FIX_3D:
            self._fuse_gps(kf, gps.alt_amsl_m, t, dt_s, on_ground)
            changed = True
        if rng is not None and self.src_rng.on:
            step_m = self._fuse_rng(kf, rng.distance_m, t, on_ground)
            changed = True
        for src in (self.src_gps, self.src_rng):
            lost = src.on and not src.dropped and src.fused and math.isfinite(src.heard_s)
            if lost and t - src.heard_s > SRC_TIMEOUT_S:
                src.heard_s = -math.inf
                self._events.add(Severity.WARNING, f"EKF: {src.name} lost: no data for {SRC_TIMEOUT_S:g} s")
                changed = True
        if changed or self.status is None:
            kf.aided = self.src_gps.healthy(t) or self.src_rng.healthy(t)
            self.status = self._fusion_record(kf.bias_m, kf.var_bias_m2, t)
        self.due_s = self._next_due(t)
        return step_m

    def _next_due(self, t: float) -> float:
        """The vehicle time the sources next need a look without a report: a timeout, or a health lapsing."""
        due = math.inf
        for src in (self.src_gps, self.src_rng):
            if src.on and not src.dropped:
                if src.fused and math.isfinite(src.heard_s):
                    due = min(due, src.heard_s + SRC_TIMEOUT_S)
                if src.healthy(t):
                    due = min(due, src.valid_s + SRC_TIMEOUT_S)
        return due

    def _fusion_record(self, bias_m: float, var_bias_m2: float, t: float) -> FusionStatus:
        r = self._rng
        heard = r is not None
        return FusionStatus(bias_m, var_bias_m2, self._baro_ratio, self.src_gps.status(t), self.src_rng.status(t),
                            heard, r.distance_m if r else math.nan, r.min_m if r else math.nan,
                            r.max_m if r else math.nan)  # fmt: skip

    def _fuse_gps(self, kf: HeightFilter, alt_amsl_m: float, t: float, dt_s: float, landed: bool) -> None:
        src = self.src_gps
        interval = t - src.heard_s if math.isfinite(src.heard_s) else 0.0
        if src.heard_s == -math.inf and src.fused:
            self._events.add(Severity.INFO, f"EKF: {src.name} back")
        src.heard_s = src.valid_s = t
        delay_ticks = round(self._gps_delay_s / dt_s) if dt_s > 0 else 0
        kf.keep_history(delay_ticks)
        unset = not math.isfinite(self._gps_origin_m)
        if (unset or landed) and kf.fused_count >= ORIGIN_FUSIONS:
            # On the ground the vehicle is at home's height (0), whatever a drifting barometer says.
            self._origin_sum_m += alt_amsl_m - (0.0 if landed else kf.x0)
            self._origin_n += 1
            if self._origin_n >= ORIGIN_FIXES:
                self._gps_origin_m = self._origin_sum_m / self._origin_n
                if unset:
                    self._events.add(Severity.INFO, "EKF: GPS alt origin set, fusing")
        if not math.isfinite(self._gps_origin_m):
            return
        st = kf.fuse_height(alt_amsl_m - self._gps_origin_m, self._gps_gate, delay_ticks, fuse=not src.dropped)
        self._report(src.record(st, interval))

    def _fuse_rng(self, kf: HeightFilter, rng_m: float, t: float, on_ground: bool) -> float:
        """Returns the height step of a reset to the rangefinder (0.0 without one)."""
        src = self.src_rng
        interval = t - src.heard_s if math.isfinite(src.heard_s) else 0.0
        if src.heard_s == -math.inf and src.fused:
            self._events.add(Severity.INFO, f"EKF: {src.name} back")
        src.heard_s = t
        # A stuck rangefinder pins the altitude: whatever the vehicle does, the estimate stays and the controller
        # pushes on an error it can never close. Its noise makes equal readings in a row unlikely in the air (on the
        # ground a still vehicle may read the same); PX4's DataValidator counts repeats the same way.
        if rng_m == self._rng_m and not on_ground:
            self._rng_repeats += 1
        else:
            self._rng_repeats, self._rng_same_s = 0, t
        self._rng_m = rng_m
        if not math.isfinite(rng_m):
            return 0.0  # out of its range: alive, nothing to fuse
        src.valid_s = t
        rng_m -= self._rng_clear_m  # height of the vehicle's bottom above the ground: its altitude above home
        gate = self._rng_gate
        step = 0.0
        if self._rng_repeats >= RNG_STALE_REPEATS and t - self._rng_same_s >= RNG_STALE_S:
            self._report(src.stuck(RNG_STALE_S))
        elif (
            t - self._rng_in_range_s > RNG_REENTRY_S
            and not src.dropped
            and (rng_m - kf.x0) ** 2 > gate.gate_nis * gate.var_m2
        ):
            step = kf.reset_height(rng_m, gate.var_m2)
            self._events.add(Severity.INFO, f"EKF: rangefinder in range, height reset {step:+.2f} m")
            src.fused += 1
        else:
            # A sample right after a rejection is only tested: garbage now and then lands inside the gate, and at the
            # rangefinder's small noise one such sample moves the altitude most of its innovation (PX4's ekf2 likewise
            # fuses the rangefinder only while its readings are consistent from one to the next).
            fuse = not src.dropped and src.passed_last
            self._report(src.record(kf.fuse_height(rng_m, gate, fuse=fuse), interval))
        self._rng_in_range_s = t
        return step

    def _report(self, text: str | None) -> None:
        if text is not None:
            self._events.add(Severity.WARNING, text)

    def rng_near(self, t: float) -> bool:
        """The rangefinder is healthy and was in range within the timeout: LAND may flare."""
        return self.fusing and self.src_rng.healthy(t) and t - self._rng_in_range_s <= SRC_TIMEOUT_S

    def rng_airborne(self, t: float) -> bool:
        """The rangefinder, healthy, still measures the vehicle above the ground (its last reading itself, not the
        fused estimate): the land detector is told it still descends."""
        return self.rng_near(t) and self._rng_m - self._rng_clear_m > AIRBORNE_M
