"""What the flight modes, RTL's sequence and the mission runner steer with: the position controller's targets and
the landed state's transitions, and the event queue and parameter table they report to and read.

:class:`Steering` bundles those collaborators, handed to each mode when the core builds it; the few moves several
modes make alike (take off, start landing, stop, hold) are the functions below, so each is written once.
"""

from __future__ import annotations

from typing import NamedTuple

from .estimator import Estimate
from .events import Events
from .landed import LandedState
from .offboard import OffboardTarget
from .params import ParamSet
from .pilot import PilotStick
from .pos_control import PosControl
from .records import FlightState, Severity
from .reference import ReferenceLimits


class Steering(NamedTuple):
    pos: PosControl
    landed: LandedState
    events: Events
    params: ParamSet
    pilot: PilotStick  # the throttle stick ALT_HOLD and LOITER fly
    offboard: OffboardTarget  # the setpoint stream OFFBOARD flies (PX4's)

    @classmethod
    def build(cls, pos: PosControl, landed: LandedState, events: Events, params: ParamSet) -> Steering:
        """The bundle with a pilot's stick and an offboard setpoint of its own (none heard yet)."""
        return cls(pos, landed, events, params, PilotStick(), OffboardTarget())


def begin_takeoff(steer: Steering, est: Estimate, alt_m: float) -> None:
    """Leave the ground for ``alt_m`` (GUIDED's takeoff and AUTO's NAV_TAKEOFF)."""
    steer.pos.reset_controller()
    steer.pos.restart(max(est.alt_m, 0.0), 0.0)
    steer.pos.set_target(alt_m)
    steer.landed.set_state(FlightState.TAKEOFF)
    steer.events.add(Severity.INFO, f"Takeoff to {alt_m:.1f} m")


def start_landing(steer: Steering, est: Estimate) -> None:
    """The descent of LAND, of RTL's last phase and of a NAV_LAND item (the core descends at LAND_SPEED in the
    LANDING state)."""
    steer.pos.restart(est.alt_m, est.climb_mps)
    steer.landed.set_state(FlightState.LANDING)


def stop(steer: Steering, est: Estimate, limits: ReferenceLimits | None = None) -> None:
    """Brake to a stop under ``limits`` (None: the parameters') and hold where the path stops, in the air."""
    steer.pos.stop(est, limits)
    steer.landed.set_state(FlightState.IN_AIR)


def hold(steer: Steering, est: Estimate) -> None:
    """Hold the estimated altitude from the estimated state, in the air."""
    steer.pos.hold(est)
    steer.landed.set_state(FlightState.IN_AIR)
