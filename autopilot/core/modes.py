"""What a ground station (or a script) can ask of the flight core: arm, disarm, take off, change altitude,
change mode, re-zero the barometer. Each returns a :class:`CommandResult`; a refusal says why.

A part of :class:`~autopilot.core.flight.FlightCore` (its mixin), kept apart so the tick and the commands read
separately; the attributes it uses are the core's, declared here for the type checker.

Flight modes are ArduCopter's (``ArduCopter/mode.h``, ``mode_*.cpp``), for a vehicle that has only a vertical axis
and so is always over home:

- GUIDED (the boot mode): altitude targets from the ground station; the only mode that takes off.
- ALT_HOLD: holds the altitude it had when entered.
- LOITER: stops with the reference's acceleration limit (``ALT_ACC_MAX``, ArduCopter's ``PILOT_ACCEL_Z`` is the
  same 2.5 m/s²) and holds where it stopped.
- BRAKE: stops as hard as ArduCopter's BRAKE does on the vertical axis (``mode_brake.cpp`` sets the position
  controller to ``BRAKE_MODE_DECEL_RATE`` 7.5 m/s² and ``BRAKE_MODE_SPEED_Z`` 2.5 m/s) and holds where it stopped.
  QGroundControl's Pause button selects it.
- RTL (``mode_rtl.cpp``): climbs to ``RTL_ALT`` if below it (else returns at the altitude where it can stop), has
  no return leg (it is over home), loiters ``RTL_LOIT_TIME`` there, then descends and lands as LAND does; it
  disarms on touchdown and the mode goes back to GUIDED, like LAND. ArduCopter's ``RTL_CONE_SLOPE`` would limit the
  climb right over home to 2.5 m; it is not offered here (as if 0), so RTL always climbs to ``RTL_ALT``.
- LAND: descends at ``LAND_SPEED`` and disarms on touchdown.
- AUTO: flies the stored mission (see :mod:`.auto`).

Mode changes as ArduCopter's ``Copter::set_mode`` checks them: any mode may be selected on the ground, armed or not
(ArduCopter skips the checks while disarmed, and its modes' ``init`` accept the ground), but AUTO needs a mission,
and armed on the ground one that starts with NAV_TAKEOFF; arming is
refused in LAND, RTL, BRAKE and AUTO (their ``allows_arming`` is false); the modes that hold an altitude need an
altitude estimate ("need alt estimate"), so LOITER, BRAKE and RTL are refused while the barometer is lost.
Position-hold modes do not need a GPS here: the only position held is the altitude, from the barometer.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from .controller import AltitudeController
from .estimation import Estimation
from .failsafes import Failsafes
from .landed import LandedState
from .params import ParamSet
from .records import FS_BARO, CommandResult, FlightState, Mode, Severity
from .reference import ReferenceGenerator, ReferenceLimits, stopping_point

# ArduCopter's allows_arming() is false for these (mode.h).
NOT_ARMABLE = frozenset({Mode.AUTO, Mode.RTL, Mode.LAND, Mode.BRAKE})
# ArduCopter's BRAKE on the vertical axis: BRAKE_MODE_SPEED_Z 250 cm/s both ways, BRAKE_MODE_DECEL_RATE 750 cm/s².
BRAKE_LIMITS = ReferenceLimits(climb_max_mps=2.5, sink_max_mps=2.5, accel_max_mps2=7.5)
MIN_HOLD_ALT_M = 0.5  # a hold below this is raised to it (as ALT_HOLD and GUIDED do)
RTL_ARRIVED_M = 0.2  # RTL's climb is done when the reference and the estimate are this close (ArduCopter's 20 cm)
RTL_NONE, RTL_CLIMB, RTL_LOITER = 0, 1, 2  # RTL's phase; its descent is the LANDING state
IN_FLIGHT = (FlightState.IN_AIR, FlightState.TAKEOFF, FlightState.LANDING)


class ModeCommands:
    params: ParamSet
    estimation: Estimation
    controller: AltitudeController
    reference: ReferenceGenerator
    ref_limits: ReferenceLimits
    mode: Mode

    state: FlightState
    armed: bool
    u: float
    target_alt_m: float
    fs: Failsafes
    landed: LandedState
    _event: Callable[[Severity, str], None]
    _set_state: Callable[[FlightState], None]
    prearm_failures: Callable[[], list[str]]
    _auto_refusal: Callable[[], str]
    _auto_enter: Callable[[], None]
    _auto_leave: Callable[[], None]
    # RTL's progress (class defaults: nothing to set up per instance; the tick reads _rtl_phase only).
    _rtl_phase: int = RTL_NONE
    _rtl_timer_s: float = 0.0

    # -- commands ------------------------------------------------------------------------------------
    def arm(self, force: bool = False) -> CommandResult:
        if self.armed:
            return CommandResult(True)
        if self.state != FlightState.ON_GROUND:
            return CommandResult(False, "Arm: not on the ground")
        failures = [] if force else self.prearm_failures()
        if failures:
            return CommandResult(False, "PreArm: " + failures[0])
        self.armed = True
        self.controller.reset()
        self.landed.armed()
        self._event(Severity.INFO, "Arming motors")
        return CommandResult(True)

    def disarm(self, force: bool = False) -> CommandResult:
        if not self.armed:
            return CommandResult(True)
        if self.state != FlightState.ON_GROUND and not force:
            return CommandResult(False, "Disarm: vehicle in the air (use force)")
        self._disarm("Disarming motors")
        return CommandResult(True)

    def _disarm(self, text: str) -> None:
        self.armed = False
        self.u = 0.0
        self._set_state(FlightState.ON_GROUND)
        self.controller.reset()
        self._rtl_phase = RTL_NONE
        if self.mode in (Mode.LAND, Mode.RTL, Mode.AUTO):  # landed: back to the armable boot mode
            was_auto = self.mode == Mode.AUTO
            self.mode = Mode.GUIDED
            if was_auto:
                self._auto_leave()
        self._event(Severity.INFO, text)

    def _check_alt(self, alt_m: float) -> CommandResult | None:
        if not math.isfinite(alt_m):
            return CommandResult(False, "altitude must be finite")
        if not (0.0 < alt_m <= self.params["ALT_MAX"]):
            return CommandResult(False, f"altitude {alt_m:.1f} m outside (0, {self.params['ALT_MAX']:g}] m")
        return None

    def takeoff(self, alt_m: float | None = None) -> CommandResult:
        """Take off to ``alt_m`` above home (None, NaN or 0: TKOFF_ALT)."""
        if alt_m is None or (isinstance(alt_m, float) and math.isnan(alt_m)) or alt_m == 0.0:
            alt_m = self.params["TKOFF_ALT"]
        bad = self._check_alt(alt_m)
        if bad:
            return CommandResult(False, "Takeoff: " + bad.reason)
        if not self.armed:
            return CommandResult(False, "Takeoff: vehicle not armed")
        if self.mode != Mode.GUIDED:
            return CommandResult(False, f"Takeoff: needs GUIDED, mode is {self.mode.name}")
        if self.state != FlightState.ON_GROUND:
            return CommandResult(False, "Takeoff: already flying")
        self._begin_takeoff(alt_m)
        return CommandResult(True)

    def _begin_takeoff(self, alt_m: float) -> None:
        """Leave the ground for ``alt_m`` (GUIDED's takeoff and AUTO's NAV_TAKEOFF)."""
        est = self.estimation.estimate()
        self.controller.reset()
        self.reference.reset(max(est.alt_m, 0.0), 0.0)
        self._set_target(alt_m)
        self._set_state(FlightState.TAKEOFF)
        self._event(Severity.INFO, f"Takeoff to {alt_m:.1f} m")

    def _set_target(self, alt_m: float) -> None:
        self.target_alt_m = float(alt_m)
        self.reference.set_target(self.target_alt_m)

    def set_target_alt(self, alt_m: float) -> CommandResult:
        """Change the altitude target (GUIDED, in the air)."""
        bad = self._check_alt(alt_m)
        if bad:
            return bad
        if self.mode != Mode.GUIDED:
            return CommandResult(False, f"altitude change needs GUIDED, mode is {self.mode.name}")
        if self.state not in (FlightState.IN_AIR, FlightState.TAKEOFF):
            return CommandResult(False, "altitude change needs the vehicle in the air")
        self._set_target(alt_m)
        return CommandResult(True)

    def land(self) -> CommandResult:
        return self.set_mode(Mode.LAND)

    # -- mode changes ------------------------------------------------------------------------------------
    def _mode_refusal(self, mode: Mode) -> str:
        """Why ``mode`` cannot be entered now ("" when it can)."""
        if mode == Mode.AUTO:
            refusal = self._auto_refusal()
            if refusal:
                return refusal
        if mode in (Mode.LOITER, Mode.BRAKE, Mode.RTL, Mode.AUTO) and self.fs.bits & FS_BARO:
            return f"Mode {mode.name}: need alt estimate (baro lost)"
        return ""

    def set_mode(self, mode: int) -> CommandResult:
        try:
            mode = Mode(int(mode))
        except (ValueError, TypeError, OverflowError):
            return CommandResult(False, f"unknown mode {mode!r}")
        if mode == self.mode:
            return CommandResult(True)
        refusal = self._mode_refusal(mode)
        if refusal:
            return CommandResult(False, refusal)
        old = self.mode
        flying = self.state in IN_FLIGHT
        self.reference.limits = self.ref_limits  # BRAKE's harder limits end with BRAKE
        self._rtl_phase = RTL_NONE
        if mode == Mode.LAND:
            if self.state in (FlightState.IN_AIR, FlightState.TAKEOFF):
                self._start_landing()
            # On the ground ArduCopter allows LAND too: nothing to do but the mode change.
        elif mode == Mode.ALT_HOLD:
            if flying:
                est = self.estimation.estimate()
                self.reference.reset(est.alt_m, est.climb_mps)
                self._set_target(max(est.alt_m, MIN_HOLD_ALT_M))
                if self.state != FlightState.IN_AIR:
                    self._set_state(FlightState.IN_AIR)
        elif mode == Mode.GUIDED:
            if self.state == FlightState.LANDING:
                est = self.estimation.estimate()
                self.reference.reset(est.alt_m, est.climb_mps)
                self._set_target(max(est.alt_m, MIN_HOLD_ALT_M))
                self._set_state(FlightState.IN_AIR)
            elif old == Mode.RTL and flying:
                self._stop(self.ref_limits)  # ArduCopter's GUIDED starts at the stopping point
        elif mode in (Mode.LOITER, Mode.BRAKE):
            if flying:
                self._stop(BRAKE_LIMITS if mode == Mode.BRAKE else self.ref_limits)
        elif mode == Mode.RTL:
            if flying:
                self._rtl_start()
        self.mode = mode
        if old == Mode.AUTO:
            self._auto_leave()
        self._event(Severity.INFO, f"Mode {mode.name}")
        if self._rtl_phase:
            self._event(Severity.INFO, f"RTL: returning at {self.target_alt_m:.1f} m")
        if mode == Mode.AUTO:
            self._auto_enter()
        return CommandResult(True)

    def _start_landing(self) -> None:
        """The descent of LAND and of RTL's last phase (the tick descends at LAND_SPEED in the LANDING state)."""
        est = self.estimation.estimate()
        self.reference.reset(est.alt_m, est.climb_mps)
        self._set_state(FlightState.LANDING)

    def _stop(self, limits: ReferenceLimits) -> None:
        """Brake to a stop under ``limits`` from the estimated state and hold where the path stops."""
        est = self.estimation.estimate()
        self.reference.limits = limits
        self.reference.reset(est.alt_m, est.climb_mps)
        self._set_target(max(stopping_point(est.alt_m, est.climb_mps, limits), MIN_HOLD_ALT_M))
        if self.state != FlightState.IN_AIR:
            self._set_state(FlightState.IN_AIR)

    # -- RTL (ArduCopter mode_rtl.cpp: initial climb, return, loiter at home, land) ----------------------
    def _rtl_start(self) -> None:
        p = self.params
        self._stop(self.ref_limits)  # the return altitude is at least where the vehicle can stop
        return_alt_m = min(max(self.target_alt_m, p["RTL_ALT"] / 100.0), p["ALT_MAX"])  # cm
        self._set_target(return_alt_m)
        self._rtl_phase = RTL_CLIMB
        self._rtl_timer_s = 0.0

    def _rtl_update(self, alt_m: float, dt_s: float) -> None:
        """RTL's phases, each tick while one is active (``_rtl_phase`` non-zero) with the estimated altitude."""
        if self.mode not in (Mode.RTL, Mode.AUTO) or self.state != FlightState.IN_AIR:
            self._rtl_phase = RTL_NONE  # left by a failsafe or a disarm that did not go through set_mode
            return
        if self._rtl_phase == RTL_CLIMB:
            # ArduCopter moves on when the waypoint controller's target has arrived (and ends its final descent
            # within 20 cm); the estimate must be there too, so a raw-step reference (ALT_REF_ENABLE 0), which
            # arrives at once, still waits for the vehicle.
            target = self.target_alt_m
            if abs(self.reference.alt_m - target) < RTL_ARRIVED_M and abs(alt_m - target) < RTL_ARRIVED_M:
                self._rtl_phase = RTL_LOITER
                self._rtl_timer_s = 0.0
        else:
            self._rtl_timer_s += dt_s
            if self._rtl_timer_s * 1000.0 >= self.params["RTL_LOIT_TIME"]:
                self._rtl_phase = RTL_NONE
                self._start_landing()
                self._event(Severity.INFO, "RTL: landing")

    def rezero_baro(self) -> CommandResult:
        if self.armed:
            return CommandResult(False, "Calibration: disarm first")
        self.estimation.rezero()
        self._event(Severity.INFO, "Baro re-zero started")
        return CommandResult(True)
