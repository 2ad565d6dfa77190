"""Flying an uploaded mission from the ground station: start it as QGroundControl does, follow it, wait for the end.

Start (QGroundControl's "Start Mission" on ArduPilot, APMFirmwarePlugin::startMission): already flying, just the
mode AUTO; on the ground, GUIDED, (here: wait for the pre-arm checks), arm, then MAV_CMD_MISSION_START, which puts
ArduCopter in AUTO from the current item. The flight is followed on
MISSION_CURRENT (seq, total without home, mission_state) and MISSION_ITEM_REACHED, and ends when
- the mission ends with NAV_LAND or NAV_RETURN_TO_LAUNCH: the vehicle is on the ground and disarmed;
- otherwise: MISSION_CURRENT says COMPLETE (ArduCopter then holds position in LOITER).
A mode other than AUTO before then (a pilot or a failsafe took over) ends the wait with :class:`MissionInterrupted`.
All waits are on vehicle time (:meth:`VehicleClient.wait`).

Time left is an estimate: from the current item on, each altitude change as the shaped reference flies it
(ALT_CLIMB_MAX up, ALT_SINK_MAX down, ALT_ACC_MAX to speed up and slow down: a trapezoid, or a triangle when
short; LAND_SPEED for a landing), plus every hold (WAYPOINT and LOITER_TIME param1, CONDITION_DELAY), DO_JUMP
loops followed for the repeats not yet seen, RTL at RTL_ALT with RTL_LOIT_TIME over home. It ignores
DO_CHANGE_SPEED and the land detector's last second.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .client import CommandError, VehicleClient, VehicleError
from .mission_files import MissionItem, command_name
from .procedures import arm_in_guided, watching

C = mavlink
ALTITUDE_ITEMS = frozenset(
    (
        C.MAV_CMD_NAV_TAKEOFF,
        C.MAV_CMD_NAV_WAYPOINT,
        C.MAV_CMD_NAV_LOITER_TIME,
        C.MAV_CMD_NAV_LOITER_UNLIM,
        C.MAV_CMD_NAV_LOITER_TO_ALT,
        C.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT,
    )
)
HOLD_ITEMS = frozenset(
    (C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_TIME, C.MAV_CMD_CONDITION_DELAY, C.MAV_CMD_NAV_DELAY)
)
LANDING_ITEMS = frozenset((C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_RETURN_TO_LAUNCH))
MODE_GRACE_S = 1.0  # a mode change at the mission's end may reach us just before MISSION_CURRENT's COMPLETE
DEFAULT_RATES = {"ALT_CLIMB_MAX": 2.5, "ALT_SINK_MAX": 1.5, "ALT_ACC_MAX": 2.5, "LAND_SPEED": 50.0, "RTL_ALT": 1500.0}
DEFAULT_RATES.update(RTL_LOIT_TIME=5000.0, DISARM_DELAY=10.0)


class MissionInterrupted(VehicleError):
    """The vehicle left AUTO (``mode``) before the mission ended, at item ``seq``."""

    def __init__(self, mode: str, seq: int) -> None:
        super().__init__(f"mission interrupted at item {seq}: the vehicle switched to {mode}")
        self.mode, self.seq = mode, seq


@dataclass
class MissionTracker:
    """What MISSION_CURRENT and MISSION_ITEM_REACHED said so far (vehicle time in s)."""

    items: list[MissionItem]
    seq: int = -1
    total: int = 0
    state: int = C.MISSION_STATE_UNKNOWN
    reached: list[tuple[int, float, float]] = field(default_factory=list)  # (seq, time_s, alt_m)
    jumps_seen: dict[int, int] = field(default_factory=dict)  # DO_JUMP seq -> jumps observed
    started: bool = False
    t_s: float = math.nan
    alt_m: float = math.nan

    def on_message(self, msg) -> None:
        t = msg.get_type()
        if t == "MISSION_CURRENT":
            if 0 <= msg.seq < self.seq:
                self._jumped(self.seq, msg.seq)
            self.seq, self.total = msg.seq, msg.total
            self.state = getattr(msg, "mission_state", C.MISSION_STATE_UNKNOWN)
        elif t == "MISSION_ITEM_REACHED":
            self.reached.append((msg.seq, self.t_s, self.alt_m))

    def _jumped(self, from_seq: int, to_seq: int) -> None:
        for it in self.items[from_seq:]:
            if it.command == C.MAV_CMD_DO_JUMP and int(it.param1) == to_seq:
                self.jumps_seen[it.seq] = self.jumps_seen.get(it.seq, 0) + 1
                return

    @property
    def state_name(self) -> str:
        return mavlink.enums["MISSION_STATE"][self.state].name.replace("MISSION_STATE_", "")


def target_alt_m(item: MissionItem, home_amsl_m: float) -> float | None:
    """The altitude above home an item flies to, None for items that do not set one."""
    if item.command == C.MAV_CMD_NAV_LAND:
        return 0.0
    if item.command not in ALTITUDE_ITEMS:
        return None
    if item.frame in (C.MAV_FRAME_GLOBAL, C.MAV_FRAME_GLOBAL_INT):
        return item.z - home_amsl_m
    return item.z


def ends_with_landing(items: list[MissionItem]) -> bool:
    nav = [it for it in items[1:] if it.command < C.MAV_CMD_NAV_LAST or it.command in LANDING_ITEMS]
    return bool(nav) and nav[-1].command in LANDING_ITEMS


def move_s(distance_m: float, speed_mps: float, accel_mps2: float) -> float:
    """Time to move ``distance_m`` from rest to rest at most ``speed_mps``, speeding up and slowing down at
    ``accel_mps2``: a trapezoidal speed profile, or a triangular one when the move is too short to reach the speed."""
    if distance_m <= 0.0:
        return 0.0
    if not math.isfinite(accel_mps2):
        return distance_m / speed_mps
    if distance_m >= speed_mps**2 / accel_mps2:
        return distance_m / speed_mps + speed_mps / accel_mps2
    return 2.0 * math.sqrt(distance_m / accel_mps2)


def time_left_s(tracker: MissionTracker, rates: dict[str, float]) -> float:
    """The estimate of the module docstring, from the current item on."""
    items = tracker.items
    if tracker.state == C.MISSION_STATE_COMPLETE or not 0 < tracker.seq < len(items):
        return 0.0
    home = items[0].z
    alt = tracker.alt_m if math.isfinite(tracker.alt_m) else 0.0
    climb, sink = rates["ALT_CLIMB_MAX"], rates["ALT_SINK_MAX"]
    land = rates["LAND_SPEED"] / 100.0
    acc = rates.get("ALT_ACC_MAX", math.inf)
    reached_now = {s: t for s, t, _a in tracker.reached}
    jumps = dict(tracker.jumps_seen)
    total = 0.0
    seq, steps = tracker.seq, 0
    while 0 < seq < len(items) and steps < 1000:
        steps += 1
        it = items[seq]
        if it.command == C.MAV_CMD_DO_JUMP:
            done = jumps.get(seq, 0)
            if done < int(it.param2) and 0 < int(it.param1) < len(items):
                jumps[seq] = done + 1
                seq = int(it.param1)
                continue
            seq += 1
            continue
        if it.command == C.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            rtl = max(alt, rates["RTL_ALT"] / 100.0)
            return total + move_s(rtl - alt, climb, acc) + rates["RTL_LOIT_TIME"] / 1000.0 + rtl / land
        target = target_alt_m(it, home)
        if target is not None:
            if it.command == C.MAV_CMD_NAV_LAND:
                total += max(alt, 0.0) / land
            else:
                total += move_s(abs(target - alt), climb if target > alt else sink, acc)
            alt = target
        if it.command in HOLD_ITEMS and it.param1 > 0:
            hold = it.param1
            if seq == tracker.seq and seq in reached_now and math.isfinite(tracker.t_s):
                hold = max(0.0, hold - (tracker.t_s - reached_now[seq]))
            total += hold
        if it.command == C.MAV_CMD_NAV_LAND:
            return total
        seq += 1
    return total


def progress_line(tracker: MissionTracker, rates: dict[str, float], mode: str) -> str:
    items = tracker.items
    if not 0 <= tracker.seq < len(items):
        return f"mission  waiting for MISSION_CURRENT  alt {tracker.alt_m:.1f} m  {mode}"
    it = items[tracker.seq]
    target = target_alt_m(it, items[0].z)
    to = f" → {target:.1f} m" if target is not None else ""
    return (
        f"mission  item {tracker.seq}/{tracker.total} {command_name(it.command)}  alt {tracker.alt_m:5.1f} m{to}  "
        f"~{time_left_s(tracker, rates):.0f} s left  {tracker.state_name} {mode}"
    )


def read_rates(client: VehicleClient) -> dict[str, float]:
    """The parameters the time-left estimate uses, from the vehicle (its defaults when a read fails)."""
    rates = dict(DEFAULT_RATES)
    for name in rates:
        try:
            rates[name] = client.param_get(name, timeout_s=1.0)
        except VehicleError:
            pass
    return rates


def _start(client: VehicleClient) -> float:
    """QGroundControl's start sequence: AUTO in the air; on the ground GUIDED, arm and MISSION_START (disarming
    again if the start is refused). Returns the vehicle time the mission started."""
    if client.in_the_air():
        t_start = client.vehicle_time()
        client.set_mode("AUTO")
        return t_start
    was_armed = client.state.armed
    arm_in_guided(client)
    t_start = client.vehicle_time()
    try:
        client.mission_start()
    except CommandError:
        if not was_armed:
            client.disarm()  # armed here for nothing: leave the vehicle as it was
        raise
    return t_start


class _MissionEnd:
    """``done(state)`` for :meth:`VehicleClient.wait`: a mission ending in a landing ends landed and disarmed,
    another when the vehicle reports it complete; leaving AUTO for longer than ``MODE_GRACE_S`` interrupts it."""

    def __init__(self, tracker: MissionTracker, items: list[MissionItem]) -> None:
        self.tracker = tracker
        self.landing = ends_with_landing(items)
        self.seen_air = False
        self.left_auto_s: float | None = None  # vehicle time the mode left AUTO

    def done(self, s) -> bool:
        self.seen_air = self.seen_air or s.landed in ("TAKEOFF", "IN_AIR", "LANDING")
        if self.landing:
            finished = self.seen_air and s.landed == "ON_GROUND" and not s.armed
        else:
            finished = self.tracker.state == C.MISSION_STATE_COMPLETE and self.tracker.seq > 0
        if finished:
            return True
        if s.mode != "AUTO":
            if self.left_auto_s is None:
                self.left_auto_s = s.time_s
            if s.time_s - self.left_auto_s > MODE_GRACE_S and not (self.landing and s.landed == "ON_GROUND"):
                raise MissionInterrupted(s.mode, self.tracker.seq)
        else:
            self.left_auto_s = None
        return False


def start_and_fly(
    client: VehicleClient,
    items: list[MissionItem],
    on_message: Callable | None = None,
    on_progress: Callable[[str], None] | None = None,
) -> dict:
    """QGroundControl's start sequence, then wait (vehicle time) until the mission ends; the items reached."""
    if len(items) < 2:
        raise VehicleError("the vehicle has no mission: upload one first")
    rates = read_rates(client)
    tracker = MissionTracker(items)

    def watch(msg) -> None:
        tracker.t_s, tracker.alt_m = client.state.time_s, client.state.alt_m
        tracker.on_message(msg)
        if on_message is not None:
            on_message(msg)
        if on_progress is not None:
            on_progress(progress_line(tracker, rates, client.state.mode))

    with watching(client, watch):
        t_start = _start(client)
        mission_end = _MissionEnd(tracker, items)
        tracker.seq = max(tracker.seq, 1)
        estimate = time_left_s(tracker, rates)
        limit_s = 60.0 + 2.0 * estimate + rates["DISARM_DELAY"]
        end = client.wait(mission_end.done, vehicle_s=limit_s, what=f"mission end (estimated {estimate:.0f} s)")
        # The end is seen on the state (HEARTBEAT, EXTENDED_SYS_STATE); what the vehicle sent in the same ticks
        # (the last item's MISSION_ITEM_REACHED) may still be queued: read up to now before reporting.
        client.catch_up(wall_s=2.0)
    return {
        "items": len(items) - 1,
        "started_at_s": t_start,
        "ended_at_s": end.time_s,
        "duration_s": end.time_s - t_start,
        "estimated_s": estimate,
        # as this client saw them: the last time_boot_ms and GLOBAL_POSITION_INT before each MISSION_ITEM_REACHED
        # (the vehicle's tlog has the exact tick; `vtol-gcs analyze` reads it)
        "reached": [{"seq": s, "seen_at_s": t, "alt_seen_m": a} for s, t, a in tracker.reached],
        "jumps": {str(k): v for k, v in tracker.jumps_seen.items()},
        "landed": end.landed,
        "armed": end.armed,
        "mode": end.mode,
        "alt_m": end.alt_m,
    }
