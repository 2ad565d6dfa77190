"""Altitude setpoints in GUIDED: SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT (their z or alt;
we have no horizontal axis). Streams of setpoints are not acknowledged; a refusal is a rate-limited STATUSTEXT."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from autopilot.core.flight import FlightCore, Mode, Severity

from .frames import GLOBAL_TARGET_FRAMES, LOCAL_TARGET_FRAMES, OFFSET_FRAMES, FrameProblem, alt_above_home
from .outbox import Reply

POS_Z_IGNORED = 0b100  # POSITION_TARGET_TYPEMASK_Z_IGNORE


class GuidedTargets:
    """Collaborators: the flight core (the target, home, the current altitude) and the STATUSTEXT callable."""

    def __init__(self, core: FlightCore, text: Callable[..., None]) -> None:
        self.core = core
        self.text = text

    def handlers(self) -> dict[str, Callable[[Any, Reply], None]]:
        return {"SET_POSITION_TARGET_LOCAL_NED": self.on_target_local, "SET_POSITION_TARGET_GLOBAL_INT": self.on_global}

    def _refuse(self, text: str) -> None:
        self.text(Severity.WARNING, "Target: " + text, rate_limited=True)

    def _guided_alt(self, alt_m: float) -> None:
        if self.core.mode != Mode.GUIDED:
            self._refuse("needs GUIDED")
            return
        res = self.core.set_target_alt(alt_m)
        if not res.ok:
            self._refuse(res.reason)

    def on_target_local(self, msg: Any, reply: Reply) -> None:
        if msg.type_mask & POS_Z_IGNORED:
            return
        # NED's z is down; LOCAL_OFFSET_NED is relative to where the vehicle is.
        alt_now_m = self.core.outputs().estimate.alt_m if msg.coordinate_frame in OFFSET_FRAMES else math.nan
        alt, problem = alt_above_home(-msg.z, msg.coordinate_frame, LOCAL_TARGET_FRAMES, math.nan, alt_now_m)
        if problem is not FrameProblem.NONE:
            self._refuse("frame or z not usable")
            return
        self._guided_alt(alt)

    def on_global(self, msg: Any, reply: Reply) -> None:
        if msg.type_mask & POS_Z_IGNORED:
            return
        frame = msg.coordinate_frame
        alt, problem = alt_above_home(msg.alt, frame, GLOBAL_TARGET_FRAMES, self.core.home_amsl_m)
        if problem is FrameProblem.UNSUPPORTED:
            self._refuse(f"frame {frame} unsupported")
        elif problem is not FrameProblem.NONE:
            self._refuse(problem.value)
        else:
            self._guided_alt(alt)
