"""The offboard setpoint (PX4's Offboard mode, :mod:`.modes_px4`): what the ground station's stream last asked for,
kept for the mode to fly, and what its loss asks for. The shell decodes the stream and times its loss (OFB_LOSS_T,
on wall time); the core reads no clock."""

from __future__ import annotations

from .records import Mode

# OFB_LOSS_ACT (PX4's COM_OBL_RC_ACT values) -> the mode flown when the setpoints stop in OFFBOARD: 0 Position,
# 1 Altitude, 2 Manual (Altitude here: the vertical axis has no manual throttle), 3 Return, 4 Land, 5 Hold.
OFFBOARD_LOSS_MODES = {0: Mode.LOITER, 1: Mode.ALT_HOLD, 2: Mode.ALT_HOLD, 3: Mode.RTL, 4: Mode.LAND, 5: Mode.GUIDED}


class OffboardTarget:
    """The last setpoint: an altitude above home (m) or a climb rate (m/s, up); ``heard`` while the stream flows."""

    def __init__(self) -> None:
        self.alt_m: float | None = None
        self.climb_mps: float | None = None
        self.heard = False
        self.version = 0  # bumped by every setpoint, so the mode applies a new one once

    def update(self, alt_m: float | None, climb_mps: float | None, lost_action: int | None, mode: Mode) -> Mode | None:
        """A setpoint (``lost_action`` None), or the stream's loss: then the mode to fly if ``mode`` is OFFBOARD."""
        if lost_action is None:
            self.alt_m, self.climb_mps, self.heard = alt_m, climb_mps, True
            self.version += 1
            return None
        self.heard = False
        return OFFBOARD_LOSS_MODES.get(lost_action, Mode.GUIDED) if mode == Mode.OFFBOARD else None
