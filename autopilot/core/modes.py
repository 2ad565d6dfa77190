"""What a ground station (or a script) can ask of the flight core: arm, disarm, take off, change altitude,
change mode, re-zero the barometer. Each returns a :class:`CommandResult`; a refusal says why.

A part of :class:`~autopilot.core.flight.FlightCore` (its mixin), kept apart so the tick and the commands read
separately; the attributes it uses are the core's, declared here for the type checker.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from .baro_alt import BaroZero
from .controller import AltitudeController
from .estimator import AltitudeKF
from .params import ParamSet
from .records import CommandResult, FlightState, Mode, Severity
from .reference import ReferenceGenerator


class ModeCommands:
    params: ParamSet
    kf: AltitudeKF
    baro: BaroZero
    controller: AltitudeController
    reference: ReferenceGenerator
    mode: Mode
    state: FlightState
    armed: bool
    u: float
    target_alt_m: float
    _disarm_timer_s: float
    _event: Callable[[Severity, str], None]
    _set_state: Callable[[FlightState], None]
    prearm_failures: Callable[[], list[str]]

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
        self._disarm_timer_s = 0.0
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
        if self.mode == Mode.LAND:
            self.mode = Mode.GUIDED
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
        est = self.kf.estimate
        self.controller.reset()
        self.reference.reset(max(est.alt_m, 0.0), 0.0)
        self._set_target(alt_m)
        self._set_state(FlightState.TAKEOFF)
        self._event(Severity.INFO, f"Takeoff to {alt_m:.1f} m")
        return CommandResult(True)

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

    def set_mode(self, mode: int) -> CommandResult:
        try:
            mode = Mode(int(mode))
        except (ValueError, TypeError):
            return CommandResult(False, f"unknown mode {mode!r}")
        if mode == self.mode:
            return CommandResult(True)
        if mode == Mode.LAND:
            if self.state in (FlightState.IN_AIR, FlightState.TAKEOFF):
                est = self.kf.estimate
                self.reference.reset(est.alt_m, est.climb_mps)
                self._set_state(FlightState.LANDING)
            elif not self.armed:
                # ArduCopter allows LAND on the ground; nothing to do but the mode change.
                pass
        elif mode == Mode.ALT_HOLD:
            if self.state in (FlightState.IN_AIR, FlightState.TAKEOFF, FlightState.LANDING):
                est = self.kf.estimate
                self.reference.reset(est.alt_m, est.climb_mps)
                self._set_target(max(est.alt_m, 0.5))
                if self.state != FlightState.IN_AIR:
                    self._set_state(FlightState.IN_AIR)
        elif mode == Mode.GUIDED:
            if self.state == FlightState.LANDING:
                est = self.kf.estimate
                self.reference.reset(est.alt_m, est.climb_mps)
                self._set_target(max(est.alt_m, 0.5))
                self._set_state(FlightState.IN_AIR)
        self.mode = mode
        self._event(Severity.INFO, f"Mode {mode.name}")
        return CommandResult(True)

    def rezero_baro(self) -> CommandResult:
        if self.armed:
            return CommandResult(False, "Calibration: disarm first")
        self.baro.restart()
        self.kf.reset(0.0)
        self._event(Severity.INFO, "Baro re-zero started")
        return CommandResult(True)
