"""Altitude above home from a MAVLink frame: the one conversion every altitude a ground station sends goes through
(commands' param7 or z, SET_POSITION_TARGET_LOCAL_NED's z, SET_POSITION_TARGET_GLOBAL_INT's alt).

Each message accepts its own frames (MAVLink common.xml MAV_FRAME); the conversion is the same for all: relative
frames are above home already, AMSL frames need home's altitude, a local offset frame is relative to the current
altitude. Callers word the refusal their message has always had, from the :class:`FrameProblem` returned.
"""

from __future__ import annotations

import math
from enum import Enum

from autopilot.wire.dialect import MAV

RELATIVE_FRAMES = frozenset(
    {MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV.MAV_FRAME_LOCAL_NED}
)
AMSL_FRAMES = frozenset({MAV.MAV_FRAME_GLOBAL, MAV.MAV_FRAME_GLOBAL_INT})
OFFSET_FRAMES = frozenset({MAV.MAV_FRAME_LOCAL_OFFSET_NED})  # relative to where the vehicle is now

COMMAND_FRAMES = RELATIVE_FRAMES | AMSL_FRAMES  # COMMAND_INT / DO_CHANGE_ALTITUDE / DO_REPOSITION
GLOBAL_TARGET_FRAMES = AMSL_FRAMES | {MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
LOCAL_TARGET_FRAMES = frozenset({MAV.MAV_FRAME_LOCAL_NED}) | OFFSET_FRAMES


class FrameProblem(Enum):
    NONE = "ok"
    NOT_FINITE = "altitude not finite"
    NO_HOME = "home altitude not known"
    UNSUPPORTED = "frame not supported"


def alt_above_home(
    alt_m: float, frame: int, accepted: frozenset, home_amsl_m: float, alt_now_m: float = math.nan
) -> tuple[float, FrameProblem]:
    """``alt_m`` (up, in ``frame``) as metres above home, or (NaN, the problem). ``accepted``: the frames the
    message allows; ``alt_now_m``: the current altitude above home, for an offset frame."""
    if not math.isfinite(alt_m):
        return math.nan, FrameProblem.NOT_FINITE
    if frame not in accepted:
        return math.nan, FrameProblem.UNSUPPORTED
    if frame in RELATIVE_FRAMES:
        return alt_m, FrameProblem.NONE
    if frame in AMSL_FRAMES:
        if not math.isfinite(home_amsl_m):
            return math.nan, FrameProblem.NO_HOME
        return alt_m - home_amsl_m, FrameProblem.NONE
    return alt_m + alt_now_m, FrameProblem.NONE
