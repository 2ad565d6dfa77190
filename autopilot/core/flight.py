"""The transport-agnostic flight core: one ``step(inputs, dt_s) -> outputs`` for every runner.

It owns the barometer zero, the Kalman filter, the disturbance observer, the reference generator, the PID
controller, flight modes (ArduCopter's: see :mod:`.modes`; AUTO's missions: :mod:`.auto`), the landed-state
machine, the land detector and auto-disarm (:mod:`.landed`). The MAVLink
shell and the in-process runner both call it; nothing here reads a clock.
Commands return a :class:`CommandResult`; refusals say why. Events (for STATUSTEXT) are queued.
"""

from __future__ import annotations

import math

from .auto import AutoMission
from .controller import AltitudeController, ControlTerms, PidGains, Setpoint
from .disturbance import LAND_HOLD_M
from .estimation import Estimation
from .estimator import Estimate, EstimatorStatus
from .events import Events
from .failsafes import FailsafeAction, Failsafes
from .health import SensorHealth
from .hotpath import new_record
from .landed import LANDING, NOTHING, ON_GROUND, LandedAction, LandedState  # states the tick compares with
from .model import VehicleModel
from .modes import NOT_ARMABLE, ModeCommands
from .params import ParamSet
from .records import (
    FS_BARO,
    CoreInputs,
    CoreOutputs,
    CoreStatus,
    Failsafe,
    FlightState,
    Mode,
    Severity,
)
from .reference import ReferenceGenerator, ReferenceLimits

__all__ = ["CoreInputs", "CoreOutputs", "CoreStatus", "Failsafe", "FlightCore", "FlightState", "Mode", "Severity"]

GROUND_SETPOINT = Setpoint(0.0)  # the setpoint reported while the motors are off or idle
isfinite = math.isfinite


class FlightCore(ModeCommands, AutoMission):
    """The vehicle software, transport-agnostic. Build it from a :class:`ParamSet`."""

    def __init__(self, params: ParamSet | None = None) -> None:
        self.params = params or ParamSet()
        self._params_version = -1
        self._events = Events()
        self.landed = LandedState(self._events)
        self.fs = Failsafes(self._events)
        self.health = SensorHealth(self._events, self.params)
        self._configure()
        self.estimation = Estimation(self._events, self.params, self.model)
        self.controller = AltitudeController(self.model, self.gains)
        self.reference = ReferenceGenerator(self.ref_limits, enabled=self.ref_enabled)
        self.mode = Mode.GUIDED
        self.armed = False
        self.time_s = 0.0
        self.target_alt_m = 0.0
        self.u = 0.0
        self._init_mission()  # the stored mission and AUTO's progress (see .auto)
        # The last tick's signals (setpoint, controller terms, estimator status, barometric altitude): outputs()
        # between ticks reports them with the current state.
        self._status_key: tuple | None = None  # what the cached status record was built from (see status())
        self._status: CoreStatus | None = None
        self._tick: tuple[Setpoint, ControlTerms | None, EstimatorStatus | None, float] = (
            GROUND_SETPOINT,
            None,
            None,
            math.nan,
        )

    # -- configuration -------------------------------------------------------------------------------
    def _configure(self) -> None:
        p = self.params
        self.model = VehicleModel.from_params(p)
        self.gains = PidGains(p["ALT_KP"], p["ALT_KI"], p["ALT_KD"], -p["ALT_IMAX"], p["ALT_IMAX"])
        self.ref_limits = ReferenceLimits(p["ALT_CLIMB_MAX"], p["ALT_SINK_MAX"], p["ALT_ACC_MAX"])
        self.ref_enabled = bool(p["ALT_REF_ENABLE"])
        # Read every tick: kept as plain attributes (refreshed with the rest when the table changes).
        # MOT_SPIN_ARM as ArduCopter's: a fraction of the whole output range (0 .. u_max).
        self._u_spin_arm = p["MOT_SPIN_ARM"] * self.model.u_max
        self.landed.configure(p["DISARM_DELAY"], p["TKOFF_TIMEOUT"], p["LAND_SPEED"] / 100.0)  # cm/s: ArduCopter's
        self._params_version = p.version

    def _apply_params(self) -> None:
        """Re-read the table after a change: gains, limits and noise apply live."""
        self._configure()
        self.estimation.configure(self.model)
        self.controller.model = self.model
        self.controller.set_gains(self.gains)
        self.reference.limits = self.ref_limits
        self.reference.enabled = self.ref_enabled

    def _event(self, severity: Severity, text: str) -> None:
        self._events.add(severity, text)

    @property
    def events(self) -> list[tuple[Severity, str]]:
        """The events queued since the last drain (read-only use: ``drain_events`` takes them)."""
        return self._events.queue

    def drain_events(self) -> list[tuple[Severity, str]]:
        return self._events.drain()

    @property
    def state(self) -> FlightState:  # type: ignore[override]  # the mixins declare it, until they are parts
        return self.landed.state

    # -- state helpers -------------------------------------------------------------------------------
    @property
    def baro_fresh(self) -> bool:
        return self.estimation.fresh(self.time_s)

    @property
    def estimate(self) -> Estimate:
        return self.estimation.estimate()

    @property
    def home_amsl_m(self) -> float:
        return self.estimation.home_amsl_m()

    @property
    def failsafes(self) -> Failsafe:
        return self.fs.flags(self.estimation.health().diverged)

    def status(self) -> CoreStatus:
        """The status record as it is now."""
        h = self.estimation.health()
        return self._status_for(self.baro_fresh, h.baro_zeroed, h.converged, h.rejected, h.diverged)

    def _status_for(self, fresh: bool, zeroed: bool, converged: bool, rejected: int, diverged: bool) -> CoreStatus:
        """The status record for the current barometer freshness and estimator health. Its inputs change rarely (a
        failsafe, the baro zeroed, a mode, a rejected sample, the GPS fix, a parameter), so it is rebuilt only when
        one of them did: a tick pays for a comparison only."""
        gps_fix = self.health.gps_fix_type
        key = (self.fs.bits, diverged, zeroed, fresh, converged, self.mode, rejected, self.model, gps_fix,
               self._params_version)  # fmt: skip
        st = self._status
        if key != self._status_key or st is None:
            self._status_key = key
            st = self._status = CoreStatus(self.fs.flags(diverged), tuple(self.prearm_failures()), zeroed,
                                           self.estimation.home_amsl_m(), self.model.u_max, converged, rejected,
                                           gps_fix, self.health.gps_healthy)  # fmt: skip
        return st

    def outputs(self) -> CoreOutputs:
        """The current outputs: the last tick's signals with the state as it is now (commands change it)."""
        setpoint, terms, est_status, baro_alt = self._tick
        return CoreOutputs(
            self.time_s,
            self.u,
            self.model.thrust_n(self.u),
            self.estimation.estimate(),
            setpoint,
            self.target_alt_m,
            terms,
            est_status,
            baro_alt,
            self.baro_fresh,
            self.mode,
            self.state,
            self.armed,
            self.status(),
            self.health.gps_last,
            self.health.battery_state,
            self.mission_status,
            self.estimation.fusion(),
        )

    def _set_state(self, state: FlightState) -> None:
        self.landed.set_state(state)

    def _failsafe_action(self, act: FailsafeAction) -> None:
        if act.disarm:
            self._disarm("Disarming motors")
        if act.mode is not None:
            self.set_mode(act.mode)

    def gcs_lost(self, action: int) -> None:
        """GCS heartbeat loss (timed by the shell on wall time). action: FS_GCS_ENABLE, ArduCopter's values
        (the mode each flies: ``failsafes.GCS_FS_MODES``; 0 off)."""
        self._failsafe_action(self.fs.gcs_lost(action, self.armed, self.state))

    def gcs_regained(self) -> None:
        self.fs.gcs_regained()

    def _landed_action(self, act: LandedAction) -> None:
        """Carry out what the landed state asked for."""
        if act.land:
            self.set_mode(Mode.LAND)
        if act.touchdown and self._auto_active:
            self._auto_landed()
        if act.disarm:
            self._disarm(act.disarm)

    def prearm_failures(self) -> list[str]:
        """Reasons arming is refused, empty when every check passes."""
        reasons = self.estimation.prearm_failures(self.time_s)
        if self.mode in NOT_ARMABLE:
            reasons.append(f"mode {self.mode.name} is not armable")
        return reasons + self.fs.prearm_failures() + self.health.prearm_failures()

    # -- failsafes (DESIGN.md section 5; shown in HEARTBEAT.system_status by the shell) ------------------
    @property
    def flying(self) -> bool:
        return self.armed and self.state != FlightState.ON_GROUND

    def _baro_failsafe(self, est: Estimate) -> None:
        """No fresh barometer in flight: dead-reckon on the model and descend at LAND_SPEED, then cut."""
        if self.fs.baro_lost(est, self.state):
            self.reference.reset(est.alt_m, est.climb_mps)
            self.mode = Mode.LAND
            self._set_state(FlightState.LANDING)

    def reset_estimator(self, reason: str) -> None:
        """Called by the shell on a sim restart (time went backwards)."""
        alt = self.estimation.restart()
        self.controller.reset()
        self.reference.reset(alt)
        self.reference.set_target(self.target_alt_m if self.state != FlightState.LANDING else alt)
        self._event(Severity.WARNING, reason)

    # -- the tick ------------------------------------------------------------------------------------
    def step(self, inp: CoreInputs, dt_s: float) -> CoreOutputs:
        # Every tick runs this: members read more than once are bound to locals, and the properties
        # (baro_fresh, flying, the model's thrust) are written out.
        if self.params.version != self._params_version:
            self._apply_params()
        time_s = inp.time_s
        self.time_s = time_s
        model, fs, landed, estimation = self.model, self.fs, self.landed, self.estimation
        u = self.u
        e = estimation.update(inp, dt_s, u, landed.state == ON_GROUND, fs.bits & FS_BARO)
        est, status, baro_alt, fresh, ground_held, zeroed, converged, rejected, diverged, reset_to, step_m, near, \
            airborne, fusion = e  # fmt: skip
        if reset_to is not None or step_m:
            self._follow_estimator(reset_to, step_m)
        health = self.health
        if inp.gps is not None or inp.battery is not None or time_s > health.gps_deadline_s:
            low = health.reports(inp, self.armed)  # GPS and battery health (see .health)
            if low is not None:
                self._failsafe_action(self.fs.battery_low(low, int(self.params["BATT_FS_LOW_ACT"]), self.armed,
                                                          self.state))  # fmt: skip
        if not fresh and self.armed and landed.state != ON_GROUND and not fs.bits & FS_BARO:
            if not estimation.aided(time_s):
                self._baro_failsafe(est)

        # 2. Flight state machine.
        if self.armed:
            act = landed.update(est, dt_s, self.target_alt_m, model.thrust_coeff_n * u * u, model.weight_n,
                                fs.dead_reckoning_alt_m, airborne)  # fmt: skip
            if act is not NOTHING:
                self._landed_action(act)
        if self._rtl_phase:
            self._rtl_update(est.alt_m, dt_s)
        if self._auto_active:
            self._auto_update(est, dt_s)

        # 3. Reference and control.
        terms = None
        state = landed.state
        if not self.armed or state == ON_GROUND:
            u = self.u = self._u_spin_arm if self.armed else 0.0
            setpoint = GROUND_SETPOINT
            estimation.disturbance_reset()
        else:
            reference, controller = self.reference, self.controller
            if state == LANDING:
                # Descend at LAND_SPEED with no floor: the land detector ends it on the ground.
                land = landed.landing_sink_mps(est.alt_m, near)
                reference.alt_m -= land * dt_s
                reference.target_alt_m = reference.alt_m
                setpoint = new_record(Setpoint, (reference.alt_m, -land, 0.0))
            else:
                setpoint = reference.update(dt_s)
            xi = controller.integral_ms
            # Cancel the estimated disturbance through the feed-forward (see .disturbance). Near the ground
            # it learns nothing; in flight it reads the barometer's sample if the filter took it.
            d = estimation.disturbance(ground_held or (state == LANDING and est.alt_m < LAND_HOLD_M), est.climb_mps,
                                       baro_alt if status is not None and status.accepted else math.nan,
                                       model.thrust_coeff_n * u * u, dt_s)  # fmt: skip
            u, terms = controller.update(est.alt_m, est.climb_mps, setpoint, dt_s, d)
            if fs.bits & FS_BARO:
                controller.integral_ms = xi  # learn nothing from a dead-reckoned estimate
            spool = landed.spool() if state == LANDING else 0.0
            if spool:
                # Maybe landed: thrust spooled down towards the armed idle (land_detector.py, stage 3).
                idle_n = model.thrust_n(self._u_spin_arm)  # the armed idle: the ON_GROUND command
                u = model.u_for_thrust((1.0 - spool) * model.thrust_n(u) + spool * idle_n)
            self.u = u
        self._tick = (setpoint, terms, status, baro_alt)
        return new_record(CoreOutputs, (  # every field of CoreOutputs, in order
            time_s, u, model.thrust_coeff_n * u * u, est, setpoint, self.target_alt_m, terms, status, baro_alt,
            fresh, self.mode, state, self.armed, self._status_for(fresh, zeroed, converged, rejected, diverged),
            health.gps_last, health.battery_state, self.mission_status, fusion,
        ))  # fmt: skip

    def _follow_estimator(self, reset_to: tuple[float, float] | None, step_m: float) -> None:
        """The estimator restarted (the barometer back after its failsafe) or stepped (a rangefinder reset): the
        reference follows it, so the vehicle does not jump; the target stays where it was asked."""
        if reset_to is not None:
            self.fs.baro_recovered()
            self.reference.reset(*reset_to)
        self.reference.alt_m += step_m
