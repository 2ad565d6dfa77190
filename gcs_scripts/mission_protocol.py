"""The MAVLink mission protocol, ground-station side (services/mission.md), as methods of
:class:`gcs_scripts.client.VehicleClient`, which inherits them.

- upload: MISSION_COUNT; the vehicle asks for each item with MISSION_REQUEST_INT (or the deprecated
  MISSION_REQUEST) and gets MISSION_ITEM_INT; it ends the transfer with MISSION_ACK. A COUNT nobody answers
  is sent again; after an item, silence means the vehicle's request or our item was lost, and the item last
  asked for is sent again. A non-accepted ACK raises :class:`MissionError` with its MAV_MISSION_RESULT.
- download: MISSION_REQUEST_LIST → MISSION_COUNT, then MISSION_REQUEST_INT for each seq (each re-sent on
  silence) → MISSION_ITEM_INT (a legacy MISSION_ITEM is taken too), then MISSION_ACK.
- clear (MISSION_CLEAR_ALL → ACK), set current (MAV_CMD_DO_SET_MISSION_CURRENT), start (MAV_CMD_MISSION_START).

Every wait is on a wall-clock deadline per try with a bounded number of tries; nothing sleeps.
"""

from __future__ import annotations

import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .errors import VehicleError
from .mission_files import GLOBAL_FRAMES, MissionItem, renumber, to_int

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
MISSION_RESULT_NAMES = {k: v.name.replace("MAV_MISSION_", "") for k, v in mavlink.enums["MAV_MISSION_RESULT"].items()}
MISSION_STATE_NAMES = {k: v.name.replace("MISSION_STATE_", "") for k, v in mavlink.enums["MISSION_STATE"].items()}
# services/mission.md leaves the timeout and the number of retries to the implementation; these are the
# ground-station side's, per message.
ITEM_TIMEOUT_S = 1.5
RETRIES = 5


class MissionError(VehicleError):
    """A mission transfer that failed. ``operation``: upload, download, clear; ``result``: the MAV_MISSION_RESULT
    of the vehicle's MISSION_ACK, None when the vehicle went silent; ``seq``: the item concerned, if known."""

    def __init__(self, operation: str, result: int | None, detail: str = "", seq: int | None = None) -> None:
        self.operation, self.result, self.seq, self.detail = operation, result, seq, detail
        what = "no answer" if result is None else MISSION_RESULT_NAMES.get(result, str(result))
        where = f" at item {seq}" if seq is not None else ""
        super().__init__(f"mission {operation} failed: {what}{where}" + (f" ({detail})" if detail else ""))

    @property
    def result_name(self) -> str:
        return "no answer" if self.result is None else MISSION_RESULT_NAMES.get(self.result, str(self.result))


def item_from_message(msg: Any) -> MissionItem:
    """A MISSION_ITEM_INT (or legacy MISSION_ITEM, float degrees) as a :class:`MissionItem`."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        x, y = (to_int(x), to_int(y)) if msg.frame in GLOBAL_FRAMES else (int(round(x)), int(round(y)))
    return MissionItem(
        seq=msg.seq,
        frame=msg.frame,
        command=msg.command,
        current=msg.current,
        autocontinue=msg.autocontinue,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        x=int(x),
        y=int(y),
        z=msg.z,
        mission_type=getattr(msg, "mission_type", MISSION),
    )


class MissionProtocol:
    """Needs the client's ``conn``, ``sysid``, ``compid``, ``recv`` and ``command``."""

    conn: Any
    sysid: int | None
    compid: int
    _source: tuple[int, int]

    def _mission_msg(self, types: tuple[str, ...], mission_type: int, timeout_s: float) -> Any:
        """The next of ``types`` from the vehicle, addressed to us (or broadcast), of ``mission_type``; None on
        silence for ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            msg = self.recv(types, timeout_s=left)
            if msg is None:
                return None
            if self.sysid is not None and msg.get_srcSystem() != self.sysid:
                continue
            if getattr(msg, "target_system", 0) not in (0, self._source[0]):
                continue
            if getattr(msg, "mission_type", MISSION) != mission_type:
                continue
            return msg
        return None

    def _target(self) -> tuple[int, int]:
        return (self.sysid or 1, self.compid)

    def mission_upload(self, items: list[MissionItem], mission_type: int = MISSION) -> int:
        """Upload ``items`` (seq 0 home, renumbered in order); returns the ACK's ``opaque_id`` (0 when the vehicle or
        this pymavlink has none)."""
        items = renumber(items)
        count = len(items)
        mav = self.conn.mav
        mav.mission_count_send(*self._target(), count, mission_type)
        last_sent: int | None = None
        asked: set[int] = set()
        silences = 0
        while True:
            msg = self._mission_msg(
                ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), mission_type, ITEM_TIMEOUT_S
            )
            if msg is None:
                silences += 1
                if silences > RETRIES:
                    where = "no request for item 0" if last_sent is None else f"after item {last_sent}"
                    raise MissionError("upload", None, f"{where}, {RETRIES + 1} tries", seq=last_sent)
                if last_sent is None:
                    mav.mission_count_send(*self._target(), count, mission_type)
                else:
                    self._send_item(items[last_sent])
                continue
            silences = 0
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                    if count and len(asked) < count:
                        continue  # an ACK from before this upload (or another's): not ours
                    return int(getattr(msg, "opaque_id", 0) or 0)
                raise MissionError("upload", msg.type, seq=last_sent)
            if not 0 <= msg.seq < count:
                continue
            asked.add(msg.seq)
            last_sent = msg.seq
            self._send_item(items[msg.seq])

    def _send_item(self, item: MissionItem) -> None:
        self.conn.mav.mission_item_int_send(
            *self._target(),
            item.seq,
            item.frame,
            item.command,
            item.current,
            item.autocontinue,
            item.param1,
            item.param2,
            item.param3,
            item.param4,
            item.x,
            item.y,
            item.z,
            item.mission_type,
        )

    def mission_count(self, mission_type: int = MISSION) -> Any:
        """MISSION_REQUEST_LIST → the vehicle's MISSION_COUNT (re-asked on silence)."""
        for _ in range(RETRIES + 1):
            self.conn.mav.mission_request_list_send(*self._target(), mission_type)
            msg = self._mission_msg(("MISSION_COUNT",), mission_type, ITEM_TIMEOUT_S)
            if msg is not None:
                return msg
        raise MissionError("download", None, f"no MISSION_COUNT, {RETRIES + 1} tries")

    def mission_download(self, mission_type: int = MISSION) -> list[MissionItem]:
        count = self.mission_count(mission_type).count
        items: list[MissionItem] = []
        for seq in range(count):
            for _ in range(RETRIES + 1):
                self.conn.mav.mission_request_int_send(*self._target(), seq, mission_type)
                msg = self._await_item(seq, mission_type)
                if msg is not None:
                    items.append(item_from_message(msg))
                    break
            else:
                raise MissionError("download", None, f"{RETRIES + 1} tries", seq=seq)
        self.conn.mav.mission_ack_send(*self._target(), mavlink.MAV_MISSION_ACCEPTED, mission_type)
        return items

    def _await_item(self, seq: int, mission_type: int) -> Any:
        end = time.monotonic() + ITEM_TIMEOUT_S
        while (left := end - time.monotonic()) > 0:
            msg = self._mission_msg(("MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"), mission_type, left)
            if msg is None:
                return None
            if msg.get_type() == "MISSION_ACK":
                if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise MissionError("download", msg.type, seq=seq)
                continue
            if msg.seq == seq:
                return msg
        return None

    def mission_clear(self, mission_type: int = MISSION) -> None:
        for _ in range(RETRIES + 1):
            self.conn.mav.mission_clear_all_send(*self._target(), mission_type)
            msg = self._mission_msg(("MISSION_ACK",), mission_type, ITEM_TIMEOUT_S)
            if msg is None:
                continue
            if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                raise MissionError("clear", msg.type)
            return
        raise MissionError("clear", None, f"no MISSION_ACK, {RETRIES + 1} tries")

    def mission_set_current(self, seq: int) -> None:
        """MAV_CMD_DO_SET_MISSION_CURRENT (common.xml); a refusal raises the client's CommandError."""
        self.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, seq)

    def mission_start(self, first: int = 0, last: int = 0) -> None:
        """MAV_CMD_MISSION_START: AUTO from item ``first`` (0: the current item, as ArduCopter takes it)."""
        self.command(mavlink.MAV_CMD_MISSION_START, first, last)
