"""Missions for an altitude-only vehicle: the items, their checks, and the stored mission.

The numbers are MAVLink's (common.xml: MAV_CMD, MAV_FRAME, MAV_MISSION_RESULT, MISSION_STATE), named here because
the core imports no MAVLink code. As ArduPilot stores it, item 0 is home: a ground station uploads it and reads the
vehicle's home back in its place; the vehicle flies items 1..n. The horizontal part of an item (lat/lon, radius,
heading) is accepted and ignored: this vehicle is always over home.

Every item is checked when it arrives (:func:`check_item`), so an upload fails with the specific
MAV_MISSION_RESULT and nothing unsupported is ever met in flight.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import astuple, dataclass, fields
from enum import IntEnum
from typing import Any, NamedTuple

MISSION_CAPACITY = 256  # items, home included (MAV_MISSION_NO_SPACE beyond)


class Cmd(IntEnum):
    """The MAV_CMD values a mission may hold here."""

    NAV_WAYPOINT = 16  # param1 hold s; z altitude
    NAV_LOITER_UNLIM = 17  # z altitude; holds until the mode or the current item changes
    NAV_LOITER_TIME = 19  # param1 hold s; z altitude
    NAV_RETURN_TO_LAUNCH = 20  # RTL's climb, loiter and landing
    NAV_LAND = 21  # lands and disarms
    NAV_TAKEOFF = 22  # z altitude
    NAV_CONTINUE_AND_CHANGE_ALT = 30  # param1 0 either way / 1 climb / 2 descend; z altitude
    NAV_LOITER_TO_ALT = 31  # z altitude
    NAV_DELAY = 93  # param1 wait s, holding the altitude (MAVSDK's loiter_time_s); -1 (a time of day) is refused
    CONDITION_DELAY = 112  # param1 wait s, holding the altitude
    DO_JUMP = 177  # param1 target seq, param2 repeats (-1 forever)
    DO_CHANGE_SPEED = 178  # param1 speed type (2 climb, 3 descent; 0/1 horizontal: ignored), param2 m/s (-1, -2)


class Frame(IntEnum):
    """The MAV_FRAME values accepted. GLOBAL(_INT) altitudes are AMSL, converted by the home altitude."""

    GLOBAL = 0
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6


class Result(IntEnum):
    """MAV_MISSION_RESULT."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


class MissionState(IntEnum):
    """MISSION_STATE (MISSION_CURRENT.mission_state)."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


NAV_CMDS = frozenset(c for c in Cmd if c < 100)
ALT_CMDS = frozenset(
    {
        Cmd.NAV_WAYPOINT,
        Cmd.NAV_LOITER_UNLIM,
        Cmd.NAV_LOITER_TIME,
        Cmd.NAV_TAKEOFF,
        Cmd.NAV_CONTINUE_AND_CHANGE_ALT,
        Cmd.NAV_LOITER_TO_ALT,
    }
)
NO_ALT_NAV = frozenset({Cmd.NAV_RETURN_TO_LAUNCH, Cmd.NAV_DELAY, Cmd.NAV_LAND})  # z is not read
DELAY_CMDS = frozenset({Cmd.CONDITION_DELAY, Cmd.NAV_DELAY})  # hold the altitude param1 s
HOLD_CMDS = frozenset({Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_TIME}) | DELAY_CMDS  # param1: a hold, s
RELATIVE_FRAMES = frozenset({Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT})
AMSL_FRAMES = frozenset({Frame.GLOBAL, Frame.GLOBAL_INT})
MISSION_MODE_UNKNOWN, MISSION_MODE_ACTIVE, MISSION_MODE_SUSPENDED = 0, 1, 2  # MISSION_CURRENT.mission_mode
SPEED_CLIMB, SPEED_DESCENT = 2, 3  # DO_CHANGE_SPEED param1
HOLD_MAX_S = 86400.0  # one day: a longer hold or delay is refused as a mistake


@dataclass(frozen=True)
class MissionItem:
    """One mission item as MISSION_ITEM_INT carries it (x, y in degE7; z in m in the item's frame)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MissionItem:
        return cls(**{f.name: d[f.name] for f in fields(cls) if f.name in d})


class MissionStatus(NamedTuple):
    """MISSION_CURRENT's content: the current item (1..total, 0 with no mission), the items flown (home
    excluded), MISSION_STATE, mission_mode (1 AUTO, 2 suspended), and the mission's opaque id."""

    seq: int
    total: int
    state: MissionState
    mode: int
    opaque_id: int


@dataclass(frozen=True)
class Check:
    """What :func:`check_item` found: the MAV_MISSION_RESULT and, when refused, why (one line)."""

    result: Result
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.result == Result.ACCEPTED


ACCEPTED = Check(Result.ACCEPTED)


def check_item(item: MissionItem, count: int, alt_max_m: float) -> Check:
    """Whether item ``item`` of a mission of ``count`` items (home included) can be flown.

    Home (seq 0) is taken as it comes: the vehicle replaces it with its own home. Relative altitudes must be in
    (0, ``alt_max_m``] (0 on a waypoint means "the altitude it is at", as ArduCopter reads it); AMSL altitudes only
    need to be finite, as home is not known before the barometer is zeroed (they are checked in flight)."""
    seq, cmd = item.seq, item.command
    if seq == 0:
        return ACCEPTED
    if cmd not in Cmd.__members__.values():
        return Check(Result.UNSUPPORTED, f"item {seq}: command {cmd} not supported")
    c = Cmd(cmd)
    if item.frame not in Frame.__members__.values():
        return Check(Result.UNSUPPORTED_FRAME, f"item {seq}: frame {item.frame} not supported")
    # RTL and NAV_DELAY have no position or altitude (common.xml): MAVSDK's mission plugin sends them in
    # MAV_FRAME_MISSION and ArduPilot flies them so; every other NAV item needs a global frame for its altitude.
    if c in NAV_CMDS and c not in NO_ALT_NAV and item.frame == Frame.MISSION:
        return Check(Result.UNSUPPORTED_FRAME, f"item {seq}: {c.name} needs a global frame")
    if c in ALT_CMDS:
        z = item.z
        if not math.isfinite(z):
            return Check(Result.INVALID_PARAM7, f"item {seq}: altitude not finite")
        if item.frame in RELATIVE_FRAMES:
            zero_ok = c in (Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_UNLIM, Cmd.NAV_LOITER_TIME)
            if not (0.0 < z <= alt_max_m or (zero_ok and z == 0.0)):
                return Check(Result.INVALID_PARAM7, f"item {seq}: altitude {z:g} m outside (0, {alt_max_m:g}]")
    if c in HOLD_CMDS:
        if not (math.isfinite(item.param1) and 0.0 <= item.param1 <= HOLD_MAX_S):
            return Check(Result.INVALID_PARAM1, f"item {seq}: time {item.param1:g} s outside [0, {HOLD_MAX_S:g}]")
    if c == Cmd.NAV_CONTINUE_AND_CHANGE_ALT and item.param1 not in (0.0, 1.0, 2.0):
        return Check(Result.INVALID_PARAM1, f"item {seq}: climb/descend must be 0, 1 or 2")
    if c == Cmd.DO_JUMP:
        target, repeat = item.param1, item.param2
        if not (math.isfinite(target) and target == int(target) and 1 <= target < count and target != seq):
            return Check(Result.INVALID_PARAM1, f"item {seq}: jump target {target:g} not an item 1..{count - 1}")
        if not (math.isfinite(repeat) and repeat == int(repeat) and repeat >= -1):
            return Check(Result.INVALID_PARAM2, f"item {seq}: repeat {repeat:g} must be -1 or a count")
    if c == Cmd.DO_CHANGE_SPEED:
        kind, speed = item.param1, item.param2
        if kind not in (0.0, 1.0, 2.0, 3.0):
            return Check(Result.INVALID_PARAM1, f"item {seq}: speed type {kind:g} not 0..3")
        if not (math.isfinite(speed) and (speed > 0.0 or speed in (-1.0, -2.0))):
            return Check(Result.INVALID_PARAM2, f"item {seq}: speed {speed:g} m/s must be > 0, -1 or -2")
    return ACCEPTED


def check_count(count: int) -> Check:
    """Whether a mission of ``count`` items (home included) fits."""
    if count < 0:
        return Check(Result.INVALID, f"count {count} negative")
    if count > MISSION_CAPACITY:
        return Check(Result.NO_SPACE, f"{count} items: the vehicle holds {MISSION_CAPACITY}")
    return ACCEPTED


def opaque_id(items: Iterable[MissionItem]) -> int:
    """A non-zero id of the mission's content (MISSION_COUNT / MISSION_ACK / MISSION_CURRENT ``opaque_id``):
    a CRC-32 of the items but home, so the same plan uploaded twice has the same id."""
    crc = 0
    for it in items:
        if it.seq:
            crc = zlib.crc32(repr(astuple(it)).encode(), crc)
    return crc or 1


@dataclass(frozen=True)
class Mission:
    """A checked mission: ``items[0]`` is home (None when the mission is empty)."""

    items: tuple[MissionItem, ...] = ()

    @property
    def count(self) -> int:
        """Items held, home included (MISSION_COUNT.count)."""
        return len(self.items)

    @property
    def total(self) -> int:
        """Items flown, home excluded (MISSION_CURRENT.total)."""
        return max(len(self.items) - 1, 0)

    @property
    def opaque_id(self) -> int:
        return opaque_id(self.items) if self.items else 0

    @classmethod
    def checked(cls, items: Sequence[MissionItem], alt_max_m: float) -> tuple[Mission | None, Check]:
        """The mission of ``items`` (renumbered in order), or None and the first item's refusal."""
        n = len(items)
        bad = check_count(n)
        if not bad.ok:
            return None, bad
        out = []
        for i, it in enumerate(items):
            if it.seq != i:
                return None, Check(Result.INVALID_SEQUENCE, f"item {it.seq} where {i} was expected")
            c = check_item(it, n, alt_max_m)
            if not c.ok:
                return None, c
            out.append(it)
        return cls(tuple(out)), ACCEPTED

    def to_json(self) -> list[dict[str, Any]]:
        return [it.to_dict() for it in self.items]

    @classmethod
    def from_json(cls, data: list[dict[str, Any]], alt_max_m: float) -> tuple[Mission | None, Check]:
        try:
            items = [MissionItem.from_dict(d) for d in data]
        except (TypeError, KeyError) as exc:
            return None, Check(Result.ERROR, f"bad mission record: {exc}")
        return cls.checked(items, alt_max_m)
