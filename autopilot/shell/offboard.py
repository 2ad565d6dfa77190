"""PX4's offboard setpoint stream (``--identity px4``): SET_POSITION_TARGET_LOCAL_NED decoded once into the core's
offboard setpoint (an altitude from z, else a climb rate from vz; x, y and their rates, accelerations and yaw are
ignored: the vehicle has only a vertical axis), and the stream's loss timed on wall time (it is about a peer):
OFB_LOSS_T (PX4's COM_OF_LOSS_T) after the last setpoint, the core flies OFB_LOSS_ACT (COM_OBL_RC_ACT) if it was
in Offboard. Setpoints are not acknowledged; one the vehicle cannot use is a rate-limited STATUSTEXT."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from autopilot.core.flight import FlightCore, Mode, Severity
from autopilot.core.params import ParamSet

from .frames import LOCAL_TARGET_FRAMES, OFFSET_FRAMES, FrameProblem, alt_above_home
from .outbox import Reply

Z_IGNORED, VZ_IGNORED = 0b100, 0b100000  # POSITION_TARGET_TYPEMASK_Z_IGNORE, _VZ_IGNORE


class OffboardStream:
    """Collaborators: the flight core (the setpoint, the mode, the altitude now), the parameter table (OFB_LOSS_T,
    OFB_LOSS_ACT), the wall clock and the STATUSTEXT callable."""

    def __init__(self, core: FlightCore, params: ParamSet, wall_time: Callable[[], float],
                 text: Callable[..., None]) -> None:  # fmt: skip
        self.core = core
        self.params = params
        self.wall_time = wall_time
        self.text = text
        self.last_wall_s: float | None = None  # the last setpoint heard, None while the stream is not flowing

    def on_target_local(self, msg: Any, reply: Reply) -> None:
        alt_m = climb_mps = None
        if not msg.type_mask & Z_IGNORED:
            now_m = self.core.outputs().estimate.alt_m if msg.coordinate_frame in OFFSET_FRAMES else math.nan
            alt_m, problem = alt_above_home(-msg.z, msg.coordinate_frame, LOCAL_TARGET_FRAMES, math.nan, now_m)
            if problem is not FrameProblem.NONE:
                self.text(Severity.WARNING, "Offboard: frame or z not usable", rate_limited=True)
                return
        elif not msg.type_mask & VZ_IGNORED and math.isfinite(msg.vz):
            climb_mps = -msg.vz  # NED: down
        self.core.offboard(alt_m, climb_mps)
        self.last_wall_s = self.wall_time()

    def check_link(self) -> None:
        """Wall-clock task: the stream lost after OFB_LOSS_T; in Offboard, OFB_LOSS_ACT's mode."""
        last = self.last_wall_s
        if last is None or self.wall_time() - last <= self.params["OFB_LOSS_T"]:
            return
        self.last_wall_s = None
        in_offboard = self.core.mode == Mode.OFFBOARD
        self.core.offboard(None, None, lost_action=int(self.params["OFB_LOSS_ACT"]))
        if in_offboard:
            self.text(Severity.WARNING, "Failsafe: offboard setpoints lost")
