"""The MAVLink command protocol of :class:`~gcs_scripts.client.VehicleClient`: COMMAND_LONG resent on a missing ACK
(the confirmation field counting up), a non-accepted result raised as :class:`~gcs_scripts.errors.CommandError`
with the vehicle's STATUSTEXT reason, and the commands a ground station sends by name."""

from __future__ import annotations

import math
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .errors import CommandError, VehicleError
from .state import MODES, VehicleState


class CommandProtocol:
    """Needs the client's ``conn``, ``sysid``, ``compid``, ``state``, ``recv``, ``pump`` and ``late_acks`` (an empty
    dict at first)."""

    conn: Any
    sysid: int | None
    compid: int
    state: VehicleState
    late_acks: dict[int, int]  # per command id: ACKs still to come for the resent attempts of a call already answered

    def command(
        self, command: int, *params: float, retries: int = 3, ack_timeout_s: float = 1.0, check: bool = True
    ) -> int:
        """COMMAND_LONG with retransmission (confirmation field counts up); returns the MAV_RESULT.

        COMMAND_ACK names the command, not the attempt: when the first answer comes to a resent command, the
        vehicle still owes one for each attempt after the answered one. Those come later, and are not the next call's
        answer (an ACCEPTED that came late is no answer to the DENIED disarm that follows): the next call of the same
        command passes over that many ACKs. One that never comes (lost) costs that call a resend, not a wrong
        answer."""
        p = list(params) + [0.0] * (7 - len(params))
        n_texts = len(self.state.texts)
        owed = self.late_acks.pop(command, 0)
        for attempt in range(retries + 1):
            self.conn.mav.command_long_send(self.sysid or 1, self.compid, command, attempt, *p)
            end = time.monotonic() + ack_timeout_s
            while time.monotonic() < end:
                msg = self.recv(("COMMAND_ACK",), timeout_s=end - time.monotonic())
                if msg is not None and msg.command == command:
                    if owed:  # an earlier call's late answer
                        owed -= 1
                        continue
                    self._owe(command, attempt)  # one answer came for the attempt + 1 sent
                    if check and msg.result != mavlink.MAV_RESULT_ACCEPTED:
                        self.pump(0.05)
                        reason = "; ".join(self.state.texts[n_texts:])
                        raise CommandError(command, msg.result, reason)
                    return msg.result
        self._owe(command, owed + retries + 1)
        raise CommandError(command, None, f"after {retries + 1} tries")

    def _owe(self, command: int, acks: int) -> None:
        if acks:
            self.late_acks[command] = acks

    def arm(self, force: bool = False) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)

    def disarm(self, force: bool = False) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)

    def set_mode(self, name: str) -> None:
        mode = MODES.get(name.upper())
        if mode is None:
            raise VehicleError(f"unknown mode {name!r}: use one of {', '.join(MODES)}")
        self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def takeoff(self, alt_m: float) -> None:
        self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, alt_m)

    def land(self) -> None:
        self.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)

    def change_altitude(self, alt_m: float) -> None:
        self.command(mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, alt_m, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT)

    def set_message_rate(self, msg_id: int, rate_hz: float) -> None:
        self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz if rate_hz > 0 else -1)
