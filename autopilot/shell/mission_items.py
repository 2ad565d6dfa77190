"""Mission items as the mission protocol carries them (MISSION_ITEM_INT, the legacy MISSION_ITEM): decoded once for
:class:`~.mission_service.MissionService`, and renumbered between PX4's plans (no home item) and the core's."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from autopilot.core.mission import ACCEPTED, Check, MissionItem, Result
from autopilot.wire.dialect import MAV

MISSION_TYPE_MISSION = 0  # MAV_MISSION_TYPE
E7 = 1e7  # degE7 per degree (MISSION_ITEM_INT x, y)


def item_of(msg: Any, legacy: bool, off: int = 0) -> tuple[MissionItem, Check]:
    """The item as MISSION_ITEM_INT carries it, numbered ``off`` on (PX4's plans: see MissionService); MISSION_ITEM's
    float degrees become degE7 (the horizontal part is ignored in flight, but it must fit MISSION_ITEM_INT's int32
    to be sent back on a download)."""
    x, y, check = msg.x, msg.y, ACCEPTED
    if legacy:
        x, y = e7(x), e7(y)
        if x is None:
            x, check = 0, Check(Result.INVALID_PARAM5_X, f"item {msg.seq}: x {msg.x} not a latitude")
        if y is None:
            y, check = 0, Check(Result.INVALID_PARAM6_Y, f"item {msg.seq}: y {msg.y} not a longitude")
    item = MissionItem(
        msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
        msg.param1, msg.param2, msg.param3, msg.param4, int(x), int(y), msg.z, MISSION_TYPE_MISSION,
    )  # fmt: skip
    return renumbered(item, off), check


def renumbered(item: MissionItem, off: int) -> MissionItem:
    """``item`` with its seq, and a DO_JUMP's target, moved by ``off``."""
    if not off:
        return item
    jump = item.param1 + off if item.command == MAV.MAV_CMD_DO_JUMP else item.param1
    return dataclasses.replace(item, seq=item.seq + off, param1=jump)


def e7(deg: float) -> int | None:
    """Degrees as degE7, None when not finite or beyond int32."""
    if not math.isfinite(deg):
        return None
    e7 = int(round(deg * E7))
    return e7 if -(2**31) <= e7 < 2**31 else None
