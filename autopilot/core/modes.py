"""The flight modes: one class per mode, as ArduCopter's ``Mode`` subclasses (``mode.h``): ``enter`` (its
``init``), ``run`` each tick, ``allows_arming``, ``exit``. The core holds the current mode object and calls it; each
mode steers through the collaborators it is built with (:mod:`.steering`) and takes the vehicle's situation (the
estimate, the flight state, armed) as arguments. Their numbers and names are a table per identity
(:mod:`.mode_table`).

Flight modes are ArduCopter's (``ArduCopter/mode.h``, ``mode_*.cpp``), for a vehicle that has only a vertical axis
and so is always over home:

- GUIDED (the boot mode): altitude targets from the ground station; the only mode that takes off.
- ALT_HOLD: holds the altitude it had when entered; the throttle stick (:mod:`.pilot`) commands the climb rate.
- LOITER: stops with the reference's acceleration limit (``ALT_ACC_MAX``) and holds where it stopped; the throttle
  stick commands the climb rate, as in ALT_HOLD (on one axis ArduCopter's LOITER and ALT_HOLD fly the stick alike).
- BRAKE: stops as hard as ArduCopter's BRAKE does on the vertical axis (``mode_brake.cpp`` sets the position
  controller to ``BRAKE_MODE_DECEL_RATE`` 7.5 m/s² and ``BRAKE_MODE_SPEED_Z`` 2.5 m/s) and holds where it stopped.
  QGroundControl's Pause button selects it.
- RTL (``mode_rtl.cpp``): climbs, loiters over home and lands (its sequence: :mod:`.rtl`); it disarms on touchdown
  and the mode goes back to GUIDED, like LAND.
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

from typing import ClassVar

from .auto import MissionRunner
from .estimator import Estimate
from .pos_control import MIN_HOLD_ALT_M
from .records import FlightState, Mode, Severity
from .reference import ReferenceLimits
from .rtl import RtlSequence
from .steering import Steering, hold, start_landing, stop

# ArduCopter's BRAKE on the vertical axis: BRAKE_MODE_SPEED_Z 250 cm/s both ways, BRAKE_MODE_DECEL_RATE 750 cm/s².
BRAKE_LIMITS = ReferenceLimits(climb_max_mps=2.5, sink_max_mps=2.5, accel_max_mps2=7.5)
IN_FLIGHT = (FlightState.IN_AIR, FlightState.TAKEOFF, FlightState.LANDING)


class FlightMode:
    """One flight mode. Class attributes say what the core asks of it: ``allows_arming`` (ArduCopter's
    ``allows_arming()``), ``needs_alt_estimate`` (refused while the barometer is lost), ``lands`` (disarmed on
    touchdown, the vehicle goes back to the boot mode), ``runs`` (it has work each tick: the core calls ``run``)."""

    mode: ClassVar[Mode]
    allows_arming: ClassVar[bool] = True
    needs_alt_estimate: ClassVar[bool] = False
    lands: ClassVar[bool] = False
    runs: ClassVar[bool] = False
    manual_throttle: ClassVar[bool] = False  # ArduCopter's has_manual_throttle(): none here (no hover learnt if so)

    def __init__(self, steering: Steering, rtl: RtlSequence, runner: MissionRunner) -> None:
        self._steer = steering
        self._rtl = rtl
        self._runner = runner

    def refusal(self, armed: bool, state: FlightState) -> str:
        """Why the mode cannot be entered now ("" when it can), beyond the estimate it needs."""
        return ""

    def enter(self, est: Estimate, state: FlightState, previous: Mode) -> None:
        """The mode is selected (from ``previous``), before the change is announced."""

    def entered(self, armed: bool, est: Estimate, state: FlightState, home_amsl_m: float) -> Mode | None:
        """After the change is announced; returns a mode to select at once (AUTO with nothing to fly), else None."""
        return None

    def run(self, est: Estimate, state: FlightState, armed: bool, dt_s: float, home_amsl_m: float) -> Mode | None:
        """One tick (only modes that ``runs``); returns a mode to select, else None."""
        return None

    def exit(self) -> None:
        """Another mode was selected (or forced: a failsafe, a disarm)."""

    def arm_failures(self, prearm: list[str]) -> list[str]:
        """Why arming is refused, each with its text: the ``prearm`` failures, then the mode's own arm checks
        (ArduCopter's ``arm_checks``)."""
        return ["PreArm: " + reason for reason in prearm]


class StickMode(FlightMode):
    """A mode whose altitude the pilot's throttle stick moves (ArduCopter's ``mode_althold.cpp`` run(): the stick's
    climb rate, ``get_pilot_desired_climb_rate``, through the shaped path within PILOT_ACCEL_Z). Until a stick is
    heard it flies what it entered with, as before sticks existed; without one (released, or its stream lost) it
    holds. The climb stops short of ALT_MAX and the descent at MIN_HOLD_ALT_M (the stick does not land here)."""

    runs = True

    def run(self, est: Estimate, state: FlightState, armed: bool, dt_s: float, home_amsl_m: float) -> Mode | None:
        steer = self._steer
        pos = steer.pos
        if state != FlightState.IN_AIR or (pos.climb_rate_mps is None and not steer.pilot.active):
            return None
        p = steer.params
        climb_mps = steer.pilot.climb_rate_mps(p)
        if climb_mps:
            stop_alt_m = pos.stopping_alt_m()
            if (climb_mps > 0.0 and stop_alt_m >= p["ALT_MAX"]) or (climb_mps < 0.0 and stop_alt_m <= MIN_HOLD_ALT_M):
                climb_mps = 0.0
        pos.set_climb_rate(climb_mps, p["PILOT_ACCEL_Z"] / 100.0)  # cm/s/s: ArduCopter's
        return None

    def exit(self) -> None:
        self._steer.pos.end_climb_rate()

    def arm_failures(self, prearm: list[str]) -> list[str]:
        # ArduCopter's AP_Arming_Copter::arm_checks: a stick above the dead zone would climb at once.
        too_high = ["Arm: Throttle too high"] if self._steer.pilot.too_high(self._steer.params) else []
        return super().arm_failures(prearm) + too_high


class Guided(FlightMode):
    """Altitude targets from the ground station; the boot mode, and the only one that takes off."""

    mode = Mode.GUIDED

    def enter(self, est: Estimate, state: FlightState, previous: Mode) -> None:
        if state == FlightState.LANDING:
            hold(self._steer, est)
        elif previous == Mode.RTL and state in IN_FLIGHT:
            stop(self._steer, est)  # ArduCopter's GUIDED starts at the stopping point


class AltHold(StickMode):
    """Holds the altitude it had when entered."""

    mode = Mode.ALT_HOLD

    def enter(self, est: Estimate, state: FlightState, previous: Mode) -> None:
        if state in IN_FLIGHT:
            hold(self._steer, est)


class Loiter(StickMode):
    """Stops with the reference's acceleration limit and holds where it stopped."""

    mode = Mode.LOITER
    needs_alt_estimate = True

    def enter(self, est: Estimate, state: FlightState, previous: Mode) -> None:
        if state in IN_FLIGHT:
            stop(self._steer, est)


class Brake(FlightMode):
    """Stops as hard as ArduCopter's BRAKE (:data:`BRAKE_LIMITS`) and holds where it stopped."""

    mode = Mode.BRAKE
    allows_arming = False
    needs_alt_estimate = True

    def enter(self, est: Estimate, state: FlightState, previous: Mode) -> None:
        if state in IN_FLIGHT:
            stop(self._steer, est, BRAKE_LIMITS)


class Land(FlightMode):
    """Descends at LAND_SPEED and disarms on touchdown; on the ground only the mode changes (as ArduCopter)."""

    mode = Mode.LAND
    allows_arming = False
    lands = True

    def enter(self, est: Estimate, state: FlightState, previous: Mode) -> None:
        if state in (FlightState.IN_AIR, FlightState.TAKEOFF):
            start_landing(self._steer, est)


class Rtl(FlightMode):
    """Climbs, loiters over home, lands (:class:`~autopilot.core.rtl.RtlSequence`)."""

    mode = Mode.RTL
    allows_arming = False
    needs_alt_estimate = True
    lands = True
    runs = True

    def enter(self, est: Estimate, state: FlightState, previous: Mode) -> None:
        if state in IN_FLIGHT:
            self._rtl.start(est)

    def entered(self, armed: bool, est: Estimate, state: FlightState, home_amsl_m: float) -> Mode | None:
        if self._rtl.returning():
            self._steer.events.add(Severity.INFO, f"RTL: returning at {self._steer.pos.target():.1f} m")
        return None

    def run(self, est: Estimate, state: FlightState, armed: bool, dt_s: float, home_amsl_m: float) -> Mode | None:
        if self._rtl.returning():
            self._rtl.update(est, state, dt_s)
        return None

    def exit(self) -> None:
        self._rtl.cancel()


class Auto(FlightMode):
    """Flies the stored mission (:class:`~autopilot.core.auto.MissionRunner`)."""

    mode = Mode.AUTO
    allows_arming = False
    needs_alt_estimate = True
    lands = True
    runs = True

    def refusal(self, armed: bool, state: FlightState) -> str:
        return self._runner.refusal(armed, state)

    def entered(self, armed: bool, est: Estimate, state: FlightState, home_amsl_m: float) -> Mode | None:
        return self._runner.enter(armed, est, state, home_amsl_m)

    def run(self, est: Estimate, state: FlightState, armed: bool, dt_s: float, home_amsl_m: float) -> Mode | None:
        if self._rtl.returning():  # a NAV_RETURN_TO_LAUNCH item's sequence
            self._rtl.update(est, state, dt_s)
        if self._runner.flying():
            return self._runner.update(est, state, armed, dt_s, home_amsl_m)
        return None

    def exit(self) -> None:
        self._rtl.cancel()
        self._runner.leave()


# The classes by the core's mode (ArduCopter's numbers, records.Mode); a table per identity names them.
MODE_CLASSES: dict[Mode, type[FlightMode]] = {
    cls.mode: cls for cls in (AltHold, Auto, Guided, Loiter, Rtl, Land, Brake)
}
