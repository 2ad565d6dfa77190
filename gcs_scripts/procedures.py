"""Flight procedures shared by ``takeoff``, ``goto``, ``land`` and ``demo``: command, then wait on vehicle time.

Every wait is "held within ±tol for N s of vehicle time" with a vehicle-time limit, and ends by the client's
deadline, so the procedures are right at any lockstep speed and never hang. They raise the client's errors
(:class:`ProcedureError` when they will not start), never exit codes: the command-line layer maps those.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable

from .client import IN_AIR_STATES, VehicleClient, VehicleError, VehicleState

PREARM_VEHICLE_S = 30.0
CLIMB_ALLOWANCE_MPS = 1.0  # vehicle-time limits assume at least this climb rate (the default limit is 2.5 m/s)
SINK_ALLOWANCE_MPS = 0.25  # and this sink rate (LAND_SPEED defaults to 50 cm/s)


class ProcedureError(VehicleError):
    """A procedure that will not start: a target it will not fly, or a vehicle state it cannot start from."""


class BadTarget(ProcedureError, ValueError):
    """An altitude target at or below home (``alt_m``); nothing was sent."""

    RULE = "must be above 0 m (above home)"

    def __init__(self, alt_m: float) -> None:
        super().__init__(f"altitude {alt_m:g} m: {self.RULE}")
        self.alt_m = alt_m


class WrongState(ProcedureError):
    """The vehicle is not in a state the procedure starts from (``landed``: its landed state); nothing was sent."""

    def __init__(self, message: str, landed: str) -> None:
        super().__init__(message)
        self.landed = landed


@contextlib.contextmanager
def watching(client: VehicleClient, on_message: Callable | None):
    """``on_message`` sees every message the client reads while the procedure runs."""
    if on_message is not None:
        client.listeners.append(on_message)
    try:
        yield
    finally:
        if on_message is not None and on_message in client.listeners:
            client.listeners.remove(on_message)


def _summary(s: VehicleState) -> dict:
    return {
        "time_s": s.time_s,
        "alt_m": s.alt_m,
        "climb_mps": s.climb_mps,
        "true_alt_m": s.true_alt_m,
        "mode": s.mode,
        "armed": s.armed,
        "landed": s.landed,
    }


def arm_in_guided(client: VehicleClient) -> None:
    """On the ground: GUIDED if not already, wait for the pre-arm checks, arm if not armed."""
    if client.state.mode != "GUIDED":
        client.set_mode("GUIDED")
    client.wait_ready(vehicle_s=PREARM_VEHICLE_S)
    if not client.state.armed:
        client.arm()


def check_alt(alt_m: float) -> None:
    if not alt_m > 0:
        raise BadTarget(alt_m)


# A procedure's start: checks the landed state and sends the command; returns the result's opening fields, the
# vehicle time the command went out and the vehicle-time limit of the wait.
Start = Callable[[VehicleClient, float, float, float], tuple[dict, float, float]]


def _hold_altitude(
    client: VehicleClient,
    alt_m: float,
    tol_m: float,
    hold_s: float,
    truth: bool = False,
    on_message: Callable | None = None,
    *,
    start: Start,
) -> dict:
    """``start`` the flight to ``alt_m`` (above home), then wait until it is held ``hold_s`` within ``tol_m``."""
    check_alt(alt_m)
    with watching(client, on_message):
        head, t_cmd, limit_s = start(client, alt_m, tol_m, hold_s)
        held = client.wait_altitude(alt_m, tol_m, hold_s, vehicle_s=limit_s, truth=truth)
    return {
        **head,
        "held_from_s": held.time_s - hold_s,
        "reached_after_s": held.time_s - hold_s - t_cmd,
        **_summary(held),
    }


def _takeoff(client: VehicleClient, alt_m: float, tol_m: float, hold_s: float) -> tuple[dict, float, float]:
    """From the ground: GUIDED, wait for the pre-arm checks, arm, NAV_TAKEOFF to ``alt_m``."""
    landed = client.landed_state()
    if landed in IN_AIR_STATES:
        raise WrongState(
            f"already flying ({landed}, altitude {client.state.alt_m:.1f} m): use goto to change altitude", landed
        )
    arm_in_guided(client)
    t_cmd = client.vehicle_time()
    client.takeoff(alt_m)
    head = {"target_alt_m": alt_m, "tol_m": tol_m, "hold_s": hold_s, "takeoff_at_s": t_cmd}
    return head, t_cmd, 20.0 + alt_m / CLIMB_ALLOWANCE_MPS + hold_s


def _change_altitude(client: VehicleClient, alt_m: float, tol_m: float, hold_s: float) -> tuple[dict, float, float]:
    """In the air: DO_CHANGE_ALTITUDE to ``alt_m`` (relative to home)."""
    landed = client.landed_state()
    if landed not in IN_AIR_STATES:
        raise WrongState(f"the vehicle is not flying ({landed}): take off first", landed)
    start_alt = client.state.alt_m
    t_cmd = client.vehicle_time()
    client.change_altitude(alt_m)
    head = {"target_alt_m": alt_m, "from_alt_m": start_alt, "tol_m": tol_m, "hold_s": hold_s, "command_at_s": t_cmd}
    return head, t_cmd, 20.0 + abs(alt_m - start_alt) / min(CLIMB_ALLOWANCE_MPS, SINK_ALLOWANCE_MPS * 2) + hold_s


# takeoff_and_hold(client, alt_m, tol_m, hold_s, truth=False, on_message=None): take off to alt_m and hold it;
# goto_and_hold(...): the same in the air with DO_CHANGE_ALTITUDE. Both return the start's fields, when the hold
# began and how long after the command, and the vehicle's state then.
takeoff_and_hold = functools.partial(_hold_altitude, start=_takeoff)
goto_and_hold = functools.partial(_hold_altitude, start=_change_altitude)


def land_and_wait(client: VehicleClient, on_message: Callable | None = None) -> dict:
    """NAV_LAND and wait until the vehicle reports itself on the ground and disarmed."""
    with watching(client, on_message):
        landed = client.landed_state()
        start_alt = client.state.alt_m
        t_cmd = client.vehicle_time()
        if landed == "ON_GROUND" and not client.state.armed:
            return {"already_landed": True, "command_at_s": t_cmd, "landed_after_s": 0.0, **_summary(client.state)}
        if landed == "ON_GROUND":
            client.disarm()  # armed on the ground: nothing to descend, just disarm
        else:
            client.land()
        alt = start_alt if start_alt == start_alt else 50.0
        limit_s = 30.0 + max(alt, 0.0) / SINK_ALLOWANCE_MPS
        done = client.wait_landed(vehicle_s=limit_s, disarmed=True)
    return {
        "already_landed": False,
        "from_alt_m": start_alt,
        "command_at_s": t_cmd,
        "landed_after_s": done.time_s - t_cmd,
        **_summary(done),
    }
