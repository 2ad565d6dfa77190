"""RTL's sequence (ArduCopter ``mode_rtl.cpp``: initial climb, return, loiter at home, land) as a small state
machine, flown by the RTL mode and by AUTO's NAV_RETURN_TO_LAUNCH item.

The vehicle has only a vertical axis and so is always over home: no return leg. It climbs to ``RTL_ALT`` if below
it (else returns at the altitude where it can stop), loiters ``RTL_LOIT_TIME`` there, then descends and lands as
LAND does (the LANDING flight state; the sequence is done once the descent starts). ArduCopter's ``RTL_CONE_SLOPE``
would limit the climb right over home to 2.5 m; it is not offered here (as if 0), so RTL always climbs to
``RTL_ALT``. With the altitude fence's ceiling on it returns no higher than ``FENCE_ALT_MAX - FENCE_MARGIN``.
"""

from __future__ import annotations

from enum import IntEnum

from .estimator import Estimate
from .fence import safe_ceiling_m
from .records import FlightState, Severity
from .steering import Steering, start_landing, stop

RTL_ARRIVED_M = 0.2  # the climb is done when the reference and the estimate are this close (ArduCopter's 20 cm)


class RtlPhase(IntEnum):
    NONE = 0  # not returning (or the descent has started: the landed state runs it)
    CLIMB = 1
    LOITER = 2


NONE, CLIMB, LOITER = RtlPhase.NONE, RtlPhase.CLIMB, RtlPhase.LOITER


class RtlSequence:
    """``start(est)`` in flight; ``update(est, state, dt_s)`` each tick while ``returning()``."""

    def __init__(self, steering: Steering) -> None:
        self._steer = steering
        self.phase = NONE
        self._timer_s = 0.0

    def start(self, est: Estimate) -> float:
        """Begin the return from the estimated state; returns the return altitude (m above home)."""
        steer, p = self._steer, self._steer.params
        stop(steer, est)  # the return altitude is at least where the vehicle can stop
        # RTL_ALT in cm (ArduCopter's); no higher than the fence's ceiling less its margin (as mode_rtl.cpp)
        return_alt_m = min(max(steer.pos.target(), p["RTL_ALT"] / 100.0), p["ALT_MAX"], safe_ceiling_m(p))
        steer.pos.set_target(return_alt_m)
        self.phase = CLIMB
        self._timer_s = 0.0
        return return_alt_m

    def cancel(self) -> None:
        self.phase = NONE

    def returning(self) -> bool:
        """Climbing or loitering (the descent is the landed state's)."""
        return self.phase != NONE

    def update(self, est: Estimate, state: FlightState, dt_s: float) -> None:
        """One tick of the climb or the loiter, with the estimate and the flight state."""
        if state != FlightState.IN_AIR:
            self.phase = NONE  # left by a failsafe or a landing item
            return
        steer = self._steer
        if self.phase == CLIMB:
            # ArduCopter moves on when the waypoint controller's target has arrived (and ends its final descent
            # within 20 cm); the estimate must be there too, so a raw-step reference (ALT_REF_ENABLE 0), which
            # arrives at once, still waits for the vehicle.
            if steer.pos.arrived(est.alt_m, RTL_ARRIVED_M):
                self.phase = LOITER
                self._timer_s = 0.0
        else:
            self._timer_s += dt_s
            if self._timer_s * 1000.0 >= steer.params["RTL_LOIT_TIME"]:
                self.phase = NONE
                start_landing(steer, est)
                steer.events.add(Severity.INFO, "RTL: landing")
