"""The current flight mode and its changes, as ArduCopter's ``Copter::set_mode`` makes them: the new mode's own
checks (AUTO needs a mission), the estimate it needs, then the old mode's ``exit`` and the new one's ``enter``,
announced ("Mode LOITER").

Any mode may be selected on the ground, armed or not (ArduCopter skips the checks while disarmed, and its modes'
``init`` accept the ground), but AUTO needs a mission, and armed on the ground one that starts with NAV_TAKEOFF;
the modes that hold an altitude need an altitude estimate ("need alt estimate"), so LOITER, BRAKE, RTL and AUTO are
refused while the barometer is lost. A failsafe or a disarm changes the mode without checks or announcement
(:meth:`ModeSelector.force`).
"""

from __future__ import annotations

from .auto import MissionRunner
from .estimator import Estimate
from .mode_table import ModeTable
from .modes import MODE_CLASSES, FlightMode
from .modes_px4 import PX4_MODE_CLASSES, Takeoff
from .records import CommandResult, FlightState, Mode, Severity
from .rtl import RtlSequence
from .steering import Steering, begin_takeoff


class ModeSelector:
    """Holds one object per mode and the current one (:attr:`mode`, :attr:`current`, read by the core's tick)."""

    def __init__(self, steering: Steering, rtl: RtlSequence, runner: MissionRunner, table: ModeTable,
                 boot: Mode = Mode.GUIDED) -> None:  # fmt: skip
        self._steer = steering
        classes = MODE_CLASSES | PX4_MODE_CLASSES  # every identity's modes exist; a table says which can be selected
        self._modes = {mode: cls(steering, rtl, runner) for mode, cls in classes.items()}
        self.table = table
        self.mode = boot
        self.current: FlightMode = self._modes[boot]

    def select(self, mode: Mode, armed: bool, est: Estimate, state: FlightState, home_amsl_m: float,
               baro_lost: int) -> tuple[CommandResult, Mode | None]:  # fmt: skip
        """Change to ``mode`` if it may be entered now. Returns the result and the mode the new one asks for at
        once (AUTO with nothing to fly: LOITER), for the core to select next."""
        if mode == self.mode:
            return CommandResult(True), None
        new, name = self._modes[mode], self.table.name_of(mode)
        refusal = new.refusal(armed, state)
        if not refusal and new.needs_alt_estimate and baro_lost:
            refusal = f"Mode {name}: need alt estimate (baro lost)"
        if refusal:
            return CommandResult(False, refusal), None
        previous = self.mode
        self._steer.pos.use_limits(None)  # BRAKE's harder limits (and a mission's speeds) end with the mode
        self.current.exit()
        new.enter(est, state, previous)
        self.current, self.mode = new, mode
        self._steer.events.add(Severity.INFO, f"Mode {name}")
        return CommandResult(True), new.entered(armed, est, state, home_amsl_m)

    def force(self, mode: Mode) -> None:
        """A mode change no one asked for (a failsafe's, a disarm's): no checks, no announcement, no enter."""
        self.current.exit()
        self.current, self.mode = self._modes[mode], mode

    def name(self) -> str:
        return self.table.name_of(self.mode)

    def armable(self) -> bool:
        """Arming is allowed in the current mode: its own rule, and AUTO where a mission takes off (PX4's)."""
        return self.current.allows_arming or (self.mode == Mode.AUTO and self.table.mission_takes_off)

    def take_off(self, alt_m: float, armed: bool, est: Estimate, state: FlightState, home_amsl_m: float,
                 baro_lost: int) -> tuple[CommandResult, Mode | None]:  # fmt: skip
        """NAV_TAKEOFF to ``alt_m``: ArduCopter's armed and in GUIDED only; under an identity with a Takeoff mode
        (PX4's) that mode, from any mode, armed or not (it takes off when armed, :mod:`.modes_px4`)."""
        takeoff = self._modes[Mode.TAKEOFF]
        if not armed and Mode.TAKEOFF not in self.table:
            return CommandResult(False, "Takeoff: vehicle not armed"), None
        if Mode.TAKEOFF not in self.table and self.mode != Mode.GUIDED:
            return CommandResult(False, f"Takeoff: needs GUIDED, mode is {self.name()}"), None
        if state != FlightState.ON_GROUND:
            return CommandResult(False, "Takeoff: already flying"), None
        if Mode.TAKEOFF not in self.table:
            begin_takeoff(self._steer, est, alt_m)
            return CommandResult(True), None
        assert isinstance(takeoff, Takeoff)
        takeoff.alt_m = alt_m
        if self.mode == Mode.TAKEOFF:
            self.force(Mode.GUIDED)  # asked again on the ground: its entry takes off anew
        return self.select(Mode.TAKEOFF, armed, est, state, home_amsl_m, baro_lost)
