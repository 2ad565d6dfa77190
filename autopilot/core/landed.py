"""The landed-state part of the flight core: the flight state (MAV_LANDED_STATE), takeoff complete or timed out, the
land detector and LAND's sink rate, auto-disarm on the ground, and the landing ended by dead reckoning when the
barometer is lost.

After PX4's ``Takeoff`` class and its land detector module: one object owns the state and its timers, takes what it
judges as arguments (the estimate, the thrust applied, the failsafe's dead-reckoning altitude) and returns what the
vehicle must do (:class:`LandedAction`); the core carries it out (a mode change, the disarm). It reports its own
events ("Takeoff complete", "Landed") to the queue it is given.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .estimator import Estimate
from .events import Events
from .land_detector import LandDetector
from .records import FlightState, Severity

TAKEOFF_DONE_M = 0.1
BARO_LOST_MARGIN_M = 1.5
FLARE_M = 1.5  # with the rangefinder healthy, LAND's sink rate falls with the height below this
FLARE_MIN_MPS = 0.15  # ... to this at touchdown
# The states compared with, as module constants: an enum member's lookup through its class costs more than the
# comparison.
ON_GROUND, TAKEOFF = FlightState.ON_GROUND, FlightState.TAKEOFF
IN_AIR, LANDING = FlightState.IN_AIR, FlightState.LANDING


class LandedAction(NamedTuple):
    """What a tick of the landed state asks of the vehicle: ``land`` (the takeoff timed out: LAND mode),
    ``touchdown`` (the land detector is sure: tell the mission, then disarm), ``disarm`` (the STATUSTEXT of the
    disarm, "" for none)."""

    land: bool = False
    touchdown: bool = False
    disarm: str = ""


NOTHING = LandedAction()
TIMED_OUT = LandedAction(land=True)
TOUCHDOWN = LandedAction(touchdown=True, disarm="Disarming motors")
AUTO_DISARM = LandedAction(disarm="Auto-disarm: landed")
DEAD_RECKONED = LandedAction(disarm="Disarming motors")


class LandedState:
    """``update(...)`` once a tick while armed, but in IN_AIR (nothing to watch there: the modes and failsafes move
    the state on); ``set_state(state)`` from the modes and the core."""

    def __init__(self, events: Events) -> None:
        self._events = events
        self.state = ON_GROUND
        self._detector = LandDetector()
        self._state_time_s = 0.0
        self._disarm_timer_s = 0.0
        self._disarm_delay_s = self._tkoff_timeout_s = 0.0
        self._land_speed_mps = self._sink_mps = 0.5

    def configure(self, disarm_delay_s: float, tkoff_timeout_s: float, land_speed_mps: float) -> None:
        self._disarm_delay_s, self._tkoff_timeout_s = disarm_delay_s, tkoff_timeout_s
        self._land_speed_mps = self._sink_mps = land_speed_mps

    def set_state(self, state: FlightState) -> None:
        if state != self.state:
            self.state = state
            self._state_time_s = 0.0
            self._detector.reset()
            self._disarm_timer_s = 0.0

    def armed(self) -> None:
        """The motors were armed: auto-disarm counts from now."""
        self._disarm_timer_s = 0.0

    def spool(self) -> float:
        """How far a landing has spooled its thrust down to the armed idle (0 … 1; see the land detector)."""
        return self._detector.spool

    def landing_sink_mps(self, alt_m: float, rng_near: bool) -> float:
        """LAND's sink rate this tick: LAND_SPEED, flared near the ground while the rangefinder is healthy."""
        land = self._land_speed_mps
        if rng_near:
            land = min(land, max(FLARE_MIN_MPS, land * alt_m / FLARE_M))
        self._sink_mps = land
        return land

    def update(self, est: Estimate, dt_s: float, target_alt_m: float, thrust_n: float, weight_n: float,
               baro_lost_alt_m: float, rng_airborne: bool) -> LandedAction:  # fmt: skip
        """One armed tick. ``thrust_n``: the thrust applied over the last interval; ``baro_lost_alt_m``: the
        altitude the barometer was lost at (NaN while it is not); ``rng_airborne``: the rangefinder, healthy, still
        measures the vehicle above the ground."""
        state = self.state
        if state == ON_GROUND:
            delay = self._disarm_delay_s
            self._disarm_timer_s += dt_s
            return AUTO_DISARM if delay > 0.0 and self._disarm_timer_s >= delay else NOTHING
        if state == TAKEOFF:
            self._state_time_s += dt_s  # since the state began: read only here
            if est.alt_m >= target_alt_m - max(TAKEOFF_DONE_M, 0.01 * target_alt_m):
                self.set_state(IN_AIR)
                self._events.add(Severity.INFO, "Takeoff complete")
            elif self._state_time_s >= self._tkoff_timeout_s and est.alt_m < 0.5:
                self._events.add(Severity.WARNING, "Takeoff timed out: landing")
                return TIMED_OUT
            return NOTHING
        if state != LANDING:
            return NOTHING  # IN_AIR
        return self._landing(est, dt_s, thrust_n, weight_n, baro_lost_alt_m, rng_airborne)

    def _landing(self, est: Estimate, dt_s: float, thrust_n: float, weight_n: float, baro_lost_alt_m: float,
                 rng_airborne: bool) -> LandedAction:  # fmt: skip
        if not math.isnan(baro_lost_alt_m):
            # Without a barometer the estimate keeps descending after touchdown: once it is well below the
            # ground the vehicle has been down for a while (LAND_SPEED·t of margin); cut the motors.
            # The normal land detector below also works: the dead-reckoned estimate stops at the ground
            # once the thrust is below the weight (the filter's ground contact hint).
            if est.alt_m < -(BARO_LOST_MARGIN_M + 0.1 * baro_lost_alt_m):
                self._events.add(Severity.CRITICAL, "Baro lost: landed by dead reckoning")
                return DEAD_RECKONED
        sink = self._sink_mps
        # While the rangefinder says the vehicle is still in the air the detector sees it descending (PX4's land
        # detector likewise asks the distance sensor), so a slow flare cannot look like a touchdown.
        climb = min(est.climb_mps, -sink) if rng_airborne else est.climb_mps
        if self._detector.update(dt_s, climb, thrust_n, weight_n, sink):
            # As ArduCopter's LAND mode does: disarm as soon as the land detector is sure.
            self._events.add(Severity.INFO, "Landed")
            return TOUCHDOWN
        return NOTHING
