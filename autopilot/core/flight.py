"""The transport-agnostic flight core: one ``step(inputs, dt_s) -> outputs`` for every runner (``control`` to the
command, then ``finish``); nothing here reads a clock. It owns its parts and calls them in order (docs/architecture.md):

    sensors -> estimation (:mod:`.estimation`) -> failsafes (:mod:`.failsafes`), sensor health (:mod:`.health`)
    -> landed state (:mod:`.landed`) -> altitude fence (:mod:`.fence`) -> the current flight mode (:mod:`.modes`;
    RTL :mod:`.rtl`, AUTO :mod:`.auto`) -> position control (:mod:`.pos_control`: reference, PID) -> outputs

A part that asks for more (a mode change, a disarm) returns it and the core carries it out; no part reads another's
members (the core reads what its parts publish). Commands return a :class:`CommandResult`; events are queued.
"""

from __future__ import annotations

import math

from .auto import MissionRunner
from .controller import ControlTerms, Setpoint
from .disturbance import LAND_HOLD_M
from .estimation import Estimation
from .estimator import Estimate, EstimatorStatus
from .events import Events
from .failsafes import FailsafeAction, Failsafes
from .fence import Fence
from .fusion import FusionStatus
from .health import SensorHealth
from .hotpath import new_record
from .hover import HoverThrottle
from .landed import IN_AIR, LANDING, NOTHING, ON_GROUND, LandedAction, LandedState  # states the tick compares with
from .mission import Mission, MissionStatus
from .mode_select import ModeSelector
from .mode_table import ARDUCOPTER_MODES, ModeTable
from .model import VehicleModel
from .params import ParamSet
from .pos_control import GROUND_SETPOINT, PosControl, alt_refusal
from .records import FS_BARO, CommandResult, CoreInputs, CoreOutputs, CoreStatus, Failsafe, FlightState, Mode, Severity
from .reference import ReferenceLimits
from .rtl import RtlSequence
from .status_record import StatusRecord
from .steering import Steering, start_landing

__all__ = ["CoreInputs", "CoreOutputs", "CoreStatus", "Failsafe", "FlightCore", "FlightState", "Mode", "Severity"]


class FlightCore:
    """The vehicle software. ``modes``: the identity's mode table (the numbers ``set_mode`` takes)."""

    def __init__(self, params: ParamSet | None = None, modes: ModeTable = ARDUCOPTER_MODES) -> None:
        self.params = p = params or ParamSet()
        self._events = events = Events()
        self.model = VehicleModel.from_params(p)
        self.landed = LandedState(events)
        self.fs = Failsafes(events)
        self.health = SensorHealth(events, p)
        self.fence = Fence(events, p)
        self.estimation = Estimation(events, p, self.model)
        self.pos_control = PosControl(self.model, p)
        self.hover = HoverThrottle(p, self.pos_control.use_hover, self.estimation.disturbance_shift)
        self._steer = Steering.build(self.pos_control, self.landed, events, p)
        self._runner = MissionRunner(self._steer, rtl := RtlSequence(self._steer), modes.mission_takes_off)
        self._modes = ModeSelector(self._steer, rtl, self._runner, modes)
        self.armed, self.time_s, self.u = False, 0.0, 0.0
        self._configure()
        self._status = StatusRecord()
        # The last tick's signals (outputs() between ticks reports them with the current state).
        self._tick: tuple[Setpoint, ControlTerms | None, EstimatorStatus | None, float] = (GROUND_SETPOINT, None,
                                                                                            None, math.nan)  # fmt: skip

    # -- configuration -------------------------------------------------------------------------------
    def _configure(self) -> None:
        p = self.params
        self.model = VehicleModel.from_params(p)
        self.landed.configure(p["DISARM_DELAY"], p["TKOFF_TIMEOUT"], p["LAND_SPEED"] / 100.0)  # cm/s: ArduCopter's
        self.fence.configure()
        self._params_version = p.version

    def _apply_params(self) -> None:
        """Re-read the table after a change: gains, limits and noise apply live."""
        self._configure()
        self.estimation.configure(self.model)
        self.pos_control.configure(self.model, self.params)

    # -- what the shell reads ------------------------------------------------------------------------
    @property
    def events(self) -> list[tuple[Severity, str]]:  # queued since the last drain_events()
        return self._events.queue

    def drain_events(self) -> list[tuple[Severity, str]]:
        return self._events.drain()

    def drain_reached(self) -> list[int]:
        return self._runner.drain_reached()

    @property
    def mode(self) -> Mode:
        return self._modes.mode

    @property
    def state(self) -> FlightState:
        return self.landed.state

    @property
    def target_alt_m(self) -> float:
        return self.pos_control.target_alt_m

    @property
    def ref_limits(self) -> ReferenceLimits:
        return self.pos_control.limits

    @property
    def mission(self) -> Mission:
        return self._runner.mission

    @property
    def mission_status(self) -> MissionStatus:
        return self._runner.status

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
        return self.fs.flags(self.estimation.health().diverged) | self.fence.bits

    @property
    def flying(self) -> bool:
        return self.armed and self.state != FlightState.ON_GROUND

    def prearm_failures(self) -> list[str]:
        """Reasons arming is refused, empty when every check passes."""
        reasons = self.estimation.prearm_failures(self.time_s)
        if not self._modes.armable():
            reasons.append(f"mode {self._modes.name()} is not armable")
        return reasons + self.fs.prearm_failures() + self.health.prearm_failures() + self.fence.prearm_failures()

    def status(self) -> CoreStatus:
        """The status record as it is now."""
        h = self.estimation.health()
        return self._status_for(self.baro_fresh, h.baro_zeroed, h.converged, h.rejected, h.diverged)

    def _status_for(self, fresh: bool, zeroed: bool, converged: bool, rejected: int, diverged: bool) -> CoreStatus:
        """The status record now (see .status_record: rebuilt only when what it is built from changed)."""
        gps_fix, fence, imu = self.health.gps_fix_type, self.fence.bits, self.estimation.imu_health(self.time_s)
        key = (self.fs.bits | fence, diverged, zeroed, fresh, converged, self._modes.mode, rejected, self.model,
               gps_fix, self._params_version, imu)  # fmt: skip
        return self._status.get(key, lambda: CoreStatus(
            self.fs.flags(diverged) | fence, tuple(self.prearm_failures()), zeroed, self.estimation.home_amsl_m(),
            self.model.u_max, converged, rejected, gps_fix, self.health.gps_healthy, imu))  # fmt: skip

    def outputs(self) -> CoreOutputs:
        """The current outputs: the last tick's signals with the state as it is now (commands change it)."""
        return self._outputs(self.baro_fresh, self.estimation.estimate(), self.status(), self.estimation.fusion())

    def _outputs(self, fresh: bool, est: Estimate, status: CoreStatus, fusion: FusionStatus | None) -> CoreOutputs:
        """The outputs record, the one place it is built: the last tick's signals and the state as it is now."""
        setpoint, terms, est_status, baro_alt_m = self._tick
        u, health = self.u, self.health
        return new_record(CoreOutputs, (  # every field, in order (a per-tick record: see hotpath.new_record)
            self.time_s, u, self.model.thrust_coeff_n * u * u,  # time_s, u, thrust_n
            est, setpoint, self.pos_control.target_alt_m,  # estimate, setpoint, target_alt_m
            terms, est_status, baro_alt_m, fresh,  # terms, est_status, baro_alt_m, baro_fresh
            self._modes.mode, self.landed.state, self.armed, status,  # mode, state, armed, status
            health.gps_last, health.battery_state, self._runner.status, fusion,  # gps, battery, mission, fusion
        ))  # fmt: skip

    # -- the tick ------------------------------------------------------------------------------------
    def step(self, inp: CoreInputs, dt_s: float) -> CoreOutputs:
        """One tick: :meth:`control` to the command, then :meth:`finish` (a shell runs it after its reply)."""
        self.control(inp, dt_s)
        return self.finish()

    def finish(self) -> CoreOutputs:
        """The tick after its command: the estimation's rest (.estimation's ``settle``), the status and outputs."""
        t = self._done
        self.estimation.settle()
        status = self._status_for(t.baro_fresh, t.baro_zeroed, t.converged, t.rejected, t.diverged)
        return self._outputs(t.baro_fresh, t.estimate, status, t.fusion)

    def control(self, inp: CoreInputs, dt_s: float) -> float:
        """The tick to its command, returned. Every tick runs it: what is read more than once is bound to locals."""
        if self.params.version != self._params_version:
            self._apply_params()
        time_s = self.time_s = inp.time_s
        fs, landed, estimation, pos = self.fs, self.landed, self.estimation, self.pos_control
        u = self.u * self.hover.ratio  # the model's command for the thrust applied (see .hover: 1.0 without an IMU)
        tick = estimation.update(inp, dt_s, u, landed.state == ON_GROUND, fs.bits & FS_BARO)
        est, status, baro_alt, fresh, ground_held, _zeroed, _converged, _rejected, _diverged, reset_to, step_m, near, \
            airborne, _fusion, home = tick  # fmt: skip
        if reset_to is not None:
            fs.baro_recovered()
        if reset_to is not None or step_m:
            pos.follow(reset_to, step_m)
        if estimation.imu.failsafe_now:  # the IMU failed in flight: ArduCopter's EKF failsafe (see .imu_estimation)
            self._failsafe_action(fs.ekf_failsafe(self.armed, landed.state))
        if inp.gps is not None or inp.battery is not None or time_s > self.health.gps_deadline_s:
            self._sensor_reports(inp)
        if not fresh and self.armed and landed.state != ON_GROUND and not fs.bits & FS_BARO:
            self._baro_stale(est, time_s)
        thrust_n = self.model.thrust_coeff_n * u * u  # applied over the last interval
        if self.armed and landed.state != IN_AIR:  # in the air the modes and failsafes move the state on
            act = landed.update(est, dt_s, pos.target_alt_m, thrust_n, self.model.weight_n, fs.dead_reckoning_alt_m,
                                airborne)  # fmt: skip
            if act is not NOTHING:
                self._landed_action(act)
        if self.fence.enabled:
            self._failsafe_action(self.fence.check(est.alt_m, self.armed, landed.state))
        current = self._modes.current
        if current.runs:
            self._then(current.run(est, landed.state, self.armed, dt_s, home))
        state = landed.state
        if estimation.imu.on or self.hover.active:  # the hover throttle, learnt in a steady hover (see .hover)
            self.hover.update(estimation.imu, self.flying, current.manual_throttle, self.u, self._tick[0], est, dt_s)
        if not self.armed or state == ON_GROUND:
            setpoint, terms = GROUND_SETPOINT, None
            self.u = pos.u_spin_arm if self.armed else 0.0
            estimation.disturbance_reset()
        else:
            landing = state == LANDING
            # The disturbance to cancel (see .disturbance): learnt from an accepted barometer sample, not near ground.
            d = estimation.disturbance(ground_held or (landing and est.alt_m < LAND_HOLD_M), est.climb_mps,
                                       baro_alt if status is not None and status.accepted else math.nan, thrust_n,
                                       dt_s)  # fmt: skip
            sink, spool = (landed.landing_sink_mps(est.alt_m, near), landed.spool()) if landing else (None, 0.0)
            setpoint, self.u, terms = pos.fly(est, dt_s, d, fs.bits & FS_BARO, sink, spool)
        self._tick, self._done = (setpoint, terms, status, baro_alt), tick
        return self.u

    def _sensor_reports(self, inp: CoreInputs) -> None:
        """GPS and battery health (see .health); a battery just low is the failsafe's."""
        low = self.health.reports(inp, self.armed)
        if low is not None:
            act = self.fs.battery_low(low, int(self.params["BATT_FS_LOW_ACT"]), self.armed, self.landed.state)
            self._failsafe_action(act)

    def _baro_stale(self, est: Estimate, time_s: float) -> None:
        """No fresh barometer in flight: unless another source holds the height, dead-reckon on the model and
        descend in LAND (no mode change announced: the failsafe's text says it), then cut (see .landed)."""
        if not self.estimation.aided(time_s) and self.fs.baro_lost(est, self.landed.state):
            self._modes.force(Mode.LAND)
            start_landing(self._steer, est)

    def _failsafe_action(self, act: FailsafeAction) -> None:
        """Carry out what a failsafe or fence breach asked for; a mode refused: LAND, as ArduCopter ("RTL or Land")."""
        if act.disarm:
            self._disarm("Disarming motors")
        if act.mode is not None and not self._select(act.mode).ok:
            self._select(Mode.LAND)

    def _landed_action(self, act: LandedAction) -> None:
        """Carry out what the landed state asked for."""
        if act.land:
            self._select(Mode.LAND)
        if act.touchdown:
            self._runner.touchdown(self.landed.state)
        if act.disarm:
            self._disarm(act.disarm)

    # -- commands ------------------------------------------------------------------------------------
    def arm(self, force: bool = False) -> CommandResult:
        if self.armed:
            return CommandResult(True)
        if self.state != FlightState.ON_GROUND:
            return CommandResult(False, "Arm: not on the ground")
        if failures := [] if force else self._modes.current.arm_failures(self.prearm_failures()):
            return CommandResult(False, failures[0])
        self.armed = True
        self.pos_control.reset_controller()
        self.landed.armed()
        self._events.add(Severity.INFO, "Arming motors")
        self._then(self._modes.current.armed(self.estimate, self.state, self.home_amsl_m))
        return CommandResult(True)

    def disarm(self, force: bool = False) -> CommandResult:
        if not self.armed:
            return CommandResult(True)
        if self.state != FlightState.ON_GROUND and not force:
            return CommandResult(False, "Disarm: vehicle in the air (use force)")
        self._disarm("Disarming motors")
        return CommandResult(True)

    def _disarm(self, text: str) -> None:
        self.hover.disarmed()
        self.armed, self.u = False, 0.0
        self.landed.set_state(FlightState.ON_GROUND)
        self.pos_control.reset_controller()
        if self._modes.current.lands:  # landed: back to the armable boot mode
            self._modes.force(Mode.GUIDED)
        self._events.add(Severity.INFO, text)

    def takeoff(self, alt_m: float | None = None) -> CommandResult:
        """Take off to ``alt_m`` above home (None, NaN or 0: TKOFF_ALT)."""
        if alt_m is None or (isinstance(alt_m, float) and math.isnan(alt_m)) or alt_m == 0.0:
            alt_m = self.params["TKOFF_ALT"]
        if bad := alt_refusal(alt_m, self.params["ALT_MAX"]) or self.fence.target_refusal(alt_m):
            return CommandResult(False, "Takeoff: " + bad)
        return self._carry(self._modes.take_off(alt_m, self.armed, self.estimate, self.state, self.home_amsl_m,
                                                   self.fs.bits & FS_BARO))  # fmt: skip

    def set_target_alt(self, alt_m: float) -> CommandResult:
        """Change the altitude target (GUIDED, in the air)."""
        if bad := alt_refusal(alt_m, self.params["ALT_MAX"]) or self.fence.target_refusal(alt_m):
            return CommandResult(False, bad)
        if self.mode != Mode.GUIDED:
            return CommandResult(False, f"altitude change needs GUIDED, mode is {self._modes.name()}")
        if self.state not in (FlightState.IN_AIR, FlightState.TAKEOFF):
            return CommandResult(False, "altitude change needs the vehicle in the air")
        self.pos_control.set_target(alt_m)
        return CommandResult(True)

    def land(self) -> CommandResult:
        return self._select(Mode.LAND)

    def set_mode(self, number: int | Mode) -> CommandResult:
        """Select the identity's mode ``number`` or a core mode itself (as ArduCopter's ``Copter::set_mode``)."""
        mode = number if isinstance(number, Mode) else self._modes.table.mode_of(number)
        if mode is None:
            return CommandResult(False, f"unknown mode {number!r}")
        return self._select(mode)

    def _select(self, mode: Mode) -> CommandResult:
        return self._carry(self._modes.select(mode, self.armed, self.estimate, self.state, self.home_amsl_m,
                                              self.fs.bits & FS_BARO))  # fmt: skip

    def rezero_baro(self) -> CommandResult:
        if self.armed:
            return CommandResult(False, "Calibration: disarm first")
        self.estimation.rezero()
        self._events.add(Severity.INFO, "Baro re-zero started")
        return CommandResult(True)

    def reset_estimator(self, reason: str) -> None:
        """Called by the shell on a sim restart (time went backwards)."""
        alt = self.estimation.restart()
        self.pos_control.reset_controller()
        self.pos_control.resume(alt, to_target=self.state != FlightState.LANDING)
        self._events.add(Severity.WARNING, reason)

    def gcs_lost(self, action: int) -> None:
        """GCS heartbeat loss (timed by the shell on wall time); action: FS_GCS_ENABLE (failsafes.GCS_FS_MODES)."""
        self._failsafe_action(self.fs.gcs_lost(action, self.armed, self.state))

    def gcs_regained(self) -> None:  # the link is back: the failsafe's flag clears (the mode stays)
        self.fs.gcs_regained()

    def offboard(self, alt_m: float | None, climb_mps: float | None, lost_action: int | None = None) -> None:
        """A setpoint of PX4's offboard stream (an altitude or a climb rate), or its loss (OFB_LOSS_ACT given)."""
        if (mode := self._steer.offboard.update(alt_m, climb_mps, lost_action, self.mode)) is not None:
            self._failsafe_action(FailsafeAction(mode))

    def pilot_input(self, stick: float | None, time_s: float, lost_action: int = 0) -> None:
        """The throttle stick at ``time_s`` (0 … 1000, None released; see .pilot), or its loss: FS_THR_ENABLE given."""
        self._steer.pilot.hear(stick, time_s)
        self.fs.radio_regained()
        self._failsafe_action(self.fs.radio_lost(lost_action, self.armed, self.state, self.mode))

    # -- missions (AUTO: see .auto) ------------------------------------------------------------------
    def _then(self, mode: Mode | None) -> None:
        """Select the mode a part asked for (its result is the part's business: a refusal leaves the mode)."""
        if mode is not None:
            self._select(mode)

    def _carry(self, asked: tuple[CommandResult, Mode | None]) -> CommandResult:
        """A command's result, after selecting the mode the part it went to asked for."""
        self._then(asked[1])
        return asked[0]

    def set_mission(self, mission: Mission) -> CommandResult:
        """Replace the mission. In AUTO the current item (or the last one, if fewer) starts again."""
        self._then(self._runner.set_mission(mission, self.estimate, self.landed.state, self.home_amsl_m))
        return CommandResult(True)

    def clear_mission(self) -> CommandResult:
        return CommandResult(False, bad) if (bad := self._runner.clear_refusal()) else self.set_mission(Mission())

    def set_mission_current(self, seq: int) -> CommandResult:
        """Make item ``seq`` current (MISSION_SET_CURRENT); in AUTO it is flown at once. Seq 0 means item 1."""
        return self._carry(self._runner.set_current(seq, self.estimate, self.landed.state, self.home_amsl_m))

    def mission_start(self, first: int = 0, last: int = 0) -> CommandResult:
        """MAV_CMD_MISSION_START: AUTO from item ``first`` (0: where the mission is) to ``last`` (0: its end)."""
        if refusal := self._runner.start_refusal(first, last):
            return CommandResult(False, refusal)
        if self.mode != Mode.AUTO:
            res = self._select(Mode.AUTO)
            if res.ok:
                self._runner.set_last(int(last))
            return res
        return self._carry(self._runner.restart(int(first), int(last), self.armed, self.estimate, self.state,
                                                self.home_amsl_m))  # fmt: skip
