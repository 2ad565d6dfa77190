"""The two modes PX4 has and ArduCopter lacks, as thin behaviour over the core's own: Takeoff and Offboard.

- TAKEOFF (PX4's AUTO.TAKEOFF, ``navigator/takeoff.cpp``): on the ground, armed when entered or armed in it (as
  QGroundControl's PX4 plugin does: NAV_TAKEOFF first, then arm), it climbs to the takeoff altitude (the
  NAV_TAKEOFF's, else TKOFF_ALT, PX4's MIS_TAKEOFF_ALT) and, the takeoff complete, switches to Hold (GUIDED), as
  PX4's navigator does; entered in the air it holds at once.
- OFFBOARD (PX4's, ``flight_mode_manager`` offboard): follows the ground station's setpoint stream, an altitude or
  a climb rate (the shell decodes SET_POSITION_TARGET_LOCAL_NED's z and vz, the lateral parts ignored), which must
  be flowing before the mode is entered (PX4 refuses Offboard without one). Armed on the ground, a climb takes
  off. A climb rate stops short of ALT_MAX and of MIN_HOLD_ALT_M, as the stick's does. The stream's loss is timed
  by the shell (OFB_LOSS_T, PX4's COM_OF_LOSS_T) and flown by :mod:`.offboard` (OFB_LOSS_ACT).

No table but PX4's lists them (:data:`~autopilot.core.mode_table.PX4_MODES`), so under ArduCopter they are never
entered.
"""

from __future__ import annotations

import math

from .estimator import Estimate
from .modes import FlightMode
from .pos_control import MIN_HOLD_ALT_M
from .records import FlightState, Mode
from .steering import begin_takeoff

ON_GROUND, IN_AIR = FlightState.ON_GROUND, FlightState.IN_AIR
OFFBOARD_TAKEOFF_M = 1.0  # a climb-rate takeoff leaves the TAKEOFF state here; the rate flies on from there


class Takeoff(FlightMode):
    """Climbs to :attr:`alt_m` (NaN: TKOFF_ALT), then asks for Hold."""

    mode = Mode.TAKEOFF
    needs_alt_estimate = True
    runs = True
    alt_m = math.nan  # the next takeoff's altitude above home, set by the NAV_TAKEOFF that selects the mode

    def entered(self, armed: bool, est: Estimate, state: FlightState, home_amsl_m: float) -> Mode | None:
        if state != ON_GROUND:
            self.alt_m = math.nan
            return Mode.GUIDED
        return self.armed(est, state, home_amsl_m) if armed else None

    def armed(self, est: Estimate, state: FlightState, home_amsl_m: float) -> Mode | None:
        alt_m, self.alt_m = self.alt_m, math.nan
        begin_takeoff(self._steer, est, alt_m if math.isfinite(alt_m) else self._steer.params["TKOFF_ALT"])
        return None

    def run(self, est: Estimate, state: FlightState, armed: bool, dt_s: float, home_amsl_m: float) -> Mode | None:
        return Mode.GUIDED if state == IN_AIR else None


class Offboard(FlightMode):
    """Flies the last setpoint of the stream (:class:`OffboardTarget`, in the steering bundle)."""

    mode = Mode.OFFBOARD
    needs_alt_estimate = True
    runs = True
    _applied = -1  # the setpoint version flown

    def refusal(self, armed: bool, state: FlightState) -> str:
        return "" if self._steer.offboard.heard else "Offboard: no setpoints (stream them before the mode)"

    def enter(self, est: Estimate, state: FlightState, previous: Mode) -> None:
        self._applied = -1

    def run(self, est: Estimate, state: FlightState, armed: bool, dt_s: float, home_amsl_m: float) -> Mode | None:
        steer, target = self._steer, self._steer.offboard
        pos, p = steer.pos, steer.params
        climb, alt = target.climb_mps, target.alt_m
        if armed and state == ON_GROUND:
            if (climb or 0.0) > 0.0 or (alt or 0.0) > MIN_HOLD_ALT_M:
                begin_takeoff(steer, est, alt if alt is not None and climb is None else OFFBOARD_TAKEOFF_M)
                self._applied = -1
            return None
        if not armed or (state != IN_AIR and state != FlightState.TAKEOFF):
            return None
        if climb is not None:
            stop_alt_m = pos.stopping_alt_m()
            if (climb > 0.0 and stop_alt_m >= p["ALT_MAX"]) or (climb < 0.0 and stop_alt_m <= MIN_HOLD_ALT_M):
                climb = 0.0
            pos.set_climb_rate(climb, p["ALT_ACC_MAX"])
        elif alt is not None and self._applied != target.version:
            pos.set_target(min(max(alt, MIN_HOLD_ALT_M), p["ALT_MAX"]))
        self._applied = target.version
        return None

    def exit(self) -> None:
        self._steer.pos.end_climb_rate()


PX4_MODE_CLASSES: dict[Mode, type[FlightMode]] = {cls.mode: cls for cls in (Takeoff, Offboard)}
