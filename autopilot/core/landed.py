"""The landed-state machine of the flight core, while armed: takeoff complete or timed out, the land detector,
auto-disarm on the ground, and the landing ended by dead reckoning when the barometer is lost.

A part of :class:`~autopilot.core.flight.FlightCore` (its mixin, like :mod:`.modes` and :mod:`.health`); the
attributes it uses are the core's, declared here for the type checker. The tick calls
:meth:`LandedStates._update_state` once a tick while armed.
"""

from __future__ import annotations

from collections.abc import Callable

from .estimator import Estimate
from .land_detector import LandDetector
from .model import VehicleModel
from .records import FS_BARO, CommandResult, FlightState, Mode, Severity

TAKEOFF_DONE_M = 0.1
BARO_LOST_MARGIN_M = 1.5
# The states compared with, as module constants: an enum member's lookup through its class costs more than the
# comparison.
ON_GROUND, TAKEOFF, LANDING = FlightState.ON_GROUND, FlightState.TAKEOFF, FlightState.LANDING


class LandedStates:
    state: FlightState
    target_alt_m: float
    u: float
    model: VehicleModel
    land_detector: LandDetector
    _failsafes: int
    _disarm_delay_s: float
    _disarm_timer_s: float
    _tkoff_timeout_s: float
    _state_time_s: float
    _baro_lost_alt_m: float
    _fusing: bool
    _sink_mps: float
    _land_speed: float
    _auto_active: bool
    _event: Callable[[Severity, str], None]
    _disarm: Callable[[str], None]
    _set_state: Callable[[FlightState], None]
    _detector_climb: Callable[[float], float]
    _auto_landed: Callable[[], None]
    set_mode: Callable[[int], CommandResult]

    def _update_state(self, est: Estimate, dt_s: float) -> None:
        """The landed-state machine, while armed."""
        state = self.state
        if state == ON_GROUND:
            delay = self._disarm_delay_s
            self._disarm_timer_s += dt_s
            if delay > 0.0 and self._disarm_timer_s >= delay:
                self._disarm("Auto-disarm: landed")
            return
        if state == TAKEOFF:
            if est.alt_m >= self.target_alt_m - max(TAKEOFF_DONE_M, 0.01 * self.target_alt_m):
                self._set_state(FlightState.IN_AIR)
                self._event(Severity.INFO, "Takeoff complete")
            elif self._state_time_s >= self._tkoff_timeout_s and est.alt_m < 0.5:
                self._event(Severity.WARNING, "Takeoff timed out: landing")
                self.set_mode(Mode.LAND)
            return
        if state != LANDING:
            return  # IN_AIR: the modes and failsafes move it on
        if self._failsafes & FS_BARO:
            # Without a barometer the estimate keeps descending after touchdown: once it is well below the
            # ground the vehicle has been down for a while (LAND_SPEED·t of margin); cut the motors.
            # The normal land detector below also works: the dead-reckoned estimate stops at the ground
            # once the thrust is below the weight (the filter's ground contact hint).
            if est.alt_m < -(BARO_LOST_MARGIN_M + 0.1 * self._baro_lost_alt_m):
                self._event(Severity.CRITICAL, "Baro lost: landed by dead reckoning")
                self._disarm("Disarming motors")
                return
        model = self.model
        climb, sink = (self._detector_climb(est.climb_mps), self._sink_mps) if self._fusing else (
            est.climb_mps, self._land_speed)  # fmt: skip
        if self.land_detector.update(dt_s, climb, model.thrust_n(self.u), model.weight_n, sink):
            # As ArduCopter's LAND mode does: disarm as soon as the land detector is sure.
            self._event(Severity.INFO, "Landed")
            if self._auto_active:
                self._auto_landed()
            self._disarm("Disarming motors")
