"""The MAVLink mission protocol for the flight plan (mission_type 0) over the core's mission, and its store.

Spec: https://mavlink.io/en/services/mission.html ("Mission Protocol"); section names below refer to it. Behaviour
where the spec leaves a choice follows ArduPilot's ``MissionItemProtocol`` (libraries/GCS_MAVLink): one upload at a
time per vehicle, owned by the ground station (sysid, compid) that sent MISSION_COUNT; the vehicle asks for each
item, re-asks after ``REQUEST_RESEND_S`` of silence and gives the upload up (MAV_MISSION_OPERATION_CANCELLED) after
``UPLOAD_TIMEOUT_S`` without a new item. Items are checked as they arrive (:func:`~autopilot.core.mission.check_item`,
and :func:`~autopilot.core.fence.item_check` against the altitude fence's ceiling), so an upload fails at the first
bad item with its own MAV_MISSION_RESULT, and only a complete upload replaces the mission: a failed, cancelled or
timed-out one leaves the previous mission as it was.

Geofence (1) and rally points (2) are not served: their lists are empty, their uploads and clears UNSUPPORTED, as
is every other mission_type. Socket-free like :class:`~.param_service.ParamService`: answers go out through the
:class:`~.outbox.Reply` a message came with; timeouts run on the wall clock (``poll``), the MISSION_CURRENT and
MISSION_ITEM_REACHED notices on the vehicle clock (``notify``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from autopilot.core.fence import item_check as fence_item_check
from autopilot.core.mission import Mission, MissionItem, MissionState, Result, check_count, check_item
from autopilot.core.params import ParamSet
from autopilot.wire.dialect import MAV
from autopilot.wire.framing import WireSpec, extended_frame
from autopilot.wire.instance import HOME_LAT_E7, HOME_LON_E7

from .mission_items import E7, MISSION_TYPE_MISSION, item_of, renumbered
from .mission_store import MissionStore
from .outbox import Reply

MISSION_TYPE_FENCE, MISSION_TYPE_RALLY = 1, 2  # MAV_MISSION_TYPE (MISSION_TYPE_MISSION: .mission_items)
REQUEST_RESEND_S = 1.0  # wall: re-ask for the expected item after this silence (ArduPilot: 1 s)
UPLOAD_TIMEOUT_S = 8.0  # wall: an upload with no new item for this long is cancelled (ArduPilot: 8 s)
MAV_SEVERITY_WARNING, MAV_SEVERITY_INFO = 4, 6
_U32 = struct.Struct("<I")  # the opaque_id extension of MISSION_COUNT / MISSION_ACK (common.xml)
MESSAGES: tuple[str, ...] = ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST")
MESSAGES += ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT")

Text = Callable[[int, str], None]


# --------------------------------------------------------------------------------------------- protocol


@dataclass
class _Upload:
    """The upload in progress: who sends it, where to ask, what has arrived (items 0..len-1, checked)."""

    sender: tuple[int, int]
    reply: Reply
    count: int
    legacy: bool  # ask with MISSION_REQUEST (the sender uses the float messages)
    rx_wall_s: float  # last COUNT or accepted item
    request_wall_s: float  # last request sent
    items: list[MissionItem] = field(default_factory=list)


class MissionService:
    """Serves the core's mission over the mission protocol.

    Collaborators: the flight core (``mission``, ``set_mission``, ``clear_mission``, ``set_mission_current``,
    ``mission_status``, ``drain_reached``, ``home_amsl_m``), the parameter table (ALT_MAX for the item checks), the
    store (None: not persisted), the wall clock, a STATUSTEXT callable, ``broadcast`` (a message to every link) and
    ``send_current`` (MISSION_CURRENT to every link, built by the telemetry builder)."""

    def __init__(
        self,
        core: Any,
        params: ParamSet,
        store: MissionStore | None,
        wall_time: Callable[[], float],
        on_text: Text,
        broadcast: Callable[[Any], None],
        send_current: Callable[[], None],
        home_item: bool = True,
    ) -> None:
        self.core = core
        self._off = 0 if home_item else 1  # PX4's plans have no home item: their seq k is the core's item k + 1
        self.params = params
        self.store = store
        self.wall_time = wall_time
        self.on_text = on_text
        self.broadcast = broadcast
        self.send_current = send_current
        self._upload: _Upload | None = None
        self._done: tuple[tuple[int, int], int, int] | None = None  # last completed upload: sender, count, id
        self._legacy: set[tuple[int, int]] = set()  # senders that use MISSION_ITEM / MISSION_REQUEST
        self._sent_status = core.mission_status  # the MISSION_CURRENT content last sent (see notify)
        self._handlers: dict[str, Callable[[Any, Reply], None]] = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_ACK": self._on_ack,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
        }

    def load(self) -> str | None:
        """The stored mission into the core (at start); a warning for a bad file, else None."""
        if self.store is None:
            return None
        mission, warning = self.store.load(self.params["ALT_MAX"])
        if mission.count:
            self.core.set_mission(mission)
        return warning

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    # -- entry points -----------------------------------------------------------------------------------
    def handle(self, msg: Any, reply: Reply) -> None:
        """One mission-protocol message addressed to us (the caller checked the target)."""
        self._handlers[msg.get_type()](msg, reply)

    def poll(self) -> None:
        """Wall-clock task: re-ask for the expected item after a silence; give a silent upload up."""
        up = self._upload
        if up is None:
            return
        now = self.wall_time()
        if now - up.rx_wall_s > UPLOAD_TIMEOUT_S:
            self._upload = None
            self._ack(up.reply, up.sender, Result.OPERATION_CANCELLED)
            self.on_text(MAV_SEVERITY_WARNING, f"Mission upload timed out at item {len(up.items)}")
        elif now - up.request_wall_s >= REQUEST_RESEND_S:
            self._request(up, now)

    def notify(self) -> None:
        """Vehicle-clock task at the tick rate: MISSION_ITEM_REACHED for each item reached, then MISSION_CURRENT
        when the mission status changed, so both are in the log within a tick of the event. Idle (no mission
        running, nothing changed) it costs a comparison: the core's status is the same object until it changes."""
        status = self.core.mission_status
        if status is self._sent_status and status.state != MissionState.ACTIVE:
            return
        for seq in self.core.drain_reached():
            self.broadcast(MAV.MAVLink_mission_item_reached_message(seq - self._off))
        if status is not self._sent_status:
            self._send_current()

    def _send_current(self) -> None:
        self._sent_status = self.core.mission_status
        self.send_current()

    # -- upload ("Upload a Mission to the Vehicle") --------------------------------------------------------
    def _on_count(self, msg: Any, reply: Reply) -> None:
        sender = _sender(msg)
        kind = getattr(msg, "mission_type", 0)
        if kind != MISSION_TYPE_MISSION:
            self._ack(reply, sender, Result.UNSUPPORTED, kind)
            return
        up = self._upload
        if up is not None and up.sender != sender:
            self._ack(reply, sender, Result.DENIED)  # another ground station's upload is in progress
            self.on_text(MAV_SEVERITY_WARNING, "Mission: another upload in progress")
            return
        self._upload = None  # the same sender sending COUNT again restarts its upload
        check = check_count(msg.count + self._off)
        if not check.ok:
            self._ack(reply, sender, check.result)
            self.on_text(MAV_SEVERITY_WARNING, f"Mission: {check.reason}")
            return
        if msg.count == 0:  # an empty upload clears the mission (ArduPilot), refused in AUTO like CLEAR_ALL
            self._clear(reply, sender)
            return
        now = self.wall_time()
        self._done = None
        self._upload = _Upload(sender, reply, msg.count + self._off, sender in self._legacy, now, now)
        self._upload.items += [self._home_item()] * self._off  # PX4's numbering: home is ours, not asked for
        self._request(self._upload, now)

    def _on_item(self, msg: Any, reply: Reply) -> None:
        sender = _sender(msg)
        legacy = self._note_form(sender, msg.get_type() == "MISSION_ITEM")
        kind = getattr(msg, "mission_type", 0)
        up = self._upload
        if kind != MISSION_TYPE_MISSION:
            self._ack(reply, sender, Result.UNSUPPORTED, kind)
            return
        if up is None:
            done = self._done
            if done is not None and done[0] == sender and msg.seq + self._off == done[1] - 1:
                self._ack(reply, sender, Result.ACCEPTED, opaque=done[2])  # our ACK was lost: say it again
            return
        if up.sender != sender:
            self._ack(reply, sender, Result.DENIED)  # never mixed into another station's upload
            return
        up.legacy = legacy
        if msg.seq + self._off != len(up.items):  # a duplicate or one out of order: ask for the one expected
            self._request(up, self.wall_time())
            return
        item, check = item_of(msg, legacy, self._off)
        if check.ok:
            check = check_item(item, up.count, self.params["ALT_MAX"])
        if check.ok:  # above the altitude fence's ceiling: refused now rather than breached in flight
            check = fence_item_check(item, self.params, self.core.home_amsl_m)
        if not check.ok:
            self._upload = None
            self._ack(reply, sender, check.result)
            self.on_text(MAV_SEVERITY_WARNING, f"Mission rejected: {check.reason}")
            return
        up.items.append(item)
        up.reply = reply
        up.rx_wall_s = self.wall_time()
        if len(up.items) < up.count:
            self._request(up, up.rx_wall_s)
            return
        self._upload = None
        self._complete(up, reply)

    def _complete(self, up: _Upload, reply: Reply) -> None:
        mission, check = Mission.checked(up.items, self.params["ALT_MAX"])
        if mission is None:
            self._ack(reply, up.sender, check.result)
            self.on_text(MAV_SEVERITY_WARNING, f"Mission rejected: {check.reason}")
            return
        res = self.core.set_mission(mission)
        if not res.ok:
            self._ack(reply, up.sender, Result.DENIED)
            self.on_text(MAV_SEVERITY_WARNING, res.reason)
            return
        self._save(mission)
        self._done = (up.sender, up.count, mission.opaque_id)
        self._ack(reply, up.sender, Result.ACCEPTED, opaque=mission.opaque_id)
        self.on_text(MAV_SEVERITY_INFO, f"Mission: {mission.total} items received")

    def _request(self, up: _Upload, now: float) -> None:
        seq = len(up.items) - self._off
        sysid, compid = up.sender
        if up.legacy:
            msg = up.reply.mav.mission_request_encode(sysid, compid, seq, MISSION_TYPE_MISSION)
        else:
            msg = up.reply.mav.mission_request_int_encode(sysid, compid, seq, MISSION_TYPE_MISSION)
        up.request_wall_s = now
        up.reply(msg)

    def _on_ack(self, msg: Any, reply: Reply) -> None:
        """The uploader's ACK OPERATION_CANCELLED ends its upload ("Canceling Operations"); any other ACK is left
        alone (a download holds nothing; a late ACCEPTED of one must not end the upload started since)."""
        up = self._upload
        if (
            up is not None
            and up.sender == _sender(msg)
            and msg.type == Result.OPERATION_CANCELLED
            and getattr(msg, "mission_type", 0) == MISSION_TYPE_MISSION
        ):
            self._upload = None
            self.on_text(MAV_SEVERITY_WARNING, f"Mission upload cancelled at item {len(up.items)}")

    # -- download ("Download a Mission from the Vehicle") --------------------------------------------------
    def _on_request_list(self, msg: Any, reply: Reply) -> None:
        sender, kind = _sender(msg), getattr(msg, "mission_type", 0)
        if kind not in (MISSION_TYPE_MISSION, MISSION_TYPE_FENCE, MISSION_TYPE_RALLY):
            self._ack(reply, sender, Result.UNSUPPORTED, kind)
            return
        if kind == MISSION_TYPE_MISSION and self._upload is not None:
            self._ack(reply, sender, Result.DENIED)  # ArduPilot: no download while an upload is in progress
            return
        mission = self.core.mission
        count, opaque = (
            (max(mission.count - self._off, 0), mission.opaque_id) if kind == MISSION_TYPE_MISSION else (0, 0)
        )
        fields = (sender[0], sender[1], count, kind)
        self._frame(reply, MAV.MAVLink_mission_count_message, fields, _U32.pack(opaque))

    def _on_request(self, msg: Any, reply: Reply) -> None:
        sender, kind, seq = _sender(msg), getattr(msg, "mission_type", 0), msg.seq
        legacy = self._note_form(sender, msg.get_type() == "MISSION_REQUEST")
        if kind in (MISSION_TYPE_FENCE, MISSION_TYPE_RALLY):
            self._ack(reply, sender, Result.INVALID_SEQUENCE, kind)  # their lists are empty
            return
        if kind != MISSION_TYPE_MISSION:
            self._ack(reply, sender, Result.UNSUPPORTED, kind)
            return
        if self._upload is not None:
            self._ack(reply, sender, Result.DENIED)
            return
        items, seq = self.core.mission.items, seq + self._off
        if not self._off <= seq < len(items):
            self._ack(reply, sender, Result.INVALID_SEQUENCE)
            return
        it = renumbered(items[seq], -self._off) if seq else self._home_item()
        mav = reply.mav
        if legacy:
            x, y = it.x / E7, it.y / E7
            encode = mav.mission_item_encode
        else:
            x, y, encode = it.x, it.y, mav.mission_item_int_encode
        reply(
            encode(
                sender[0], sender[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, x, y, it.z, MISSION_TYPE_MISSION,
            )
        )  # fmt: skip

    def _home_item(self) -> MissionItem:
        """Item 0 as ArduPilot sends it: the vehicle's home, frame GLOBAL (AMSL)."""
        home = self.core.home_amsl_m
        return MissionItem(
            0, MAV.MAV_FRAME_GLOBAL, MAV.MAV_CMD_NAV_WAYPOINT, x=HOME_LAT_E7, y=HOME_LON_E7,
            z=home if math.isfinite(home) else 0.0,
        )  # fmt: skip

    # -- clear and current ("Clear Missions", "Set Current Mission Item") -----------------------------------
    def _on_clear_all(self, msg: Any, reply: Reply) -> None:
        sender, kind = _sender(msg), getattr(msg, "mission_type", 0)
        if kind != MISSION_TYPE_MISSION:
            self._ack(reply, sender, Result.UNSUPPORTED, kind)
            return
        if self._upload is not None:
            self._ack(reply, sender, Result.DENIED)
            self.on_text(MAV_SEVERITY_WARNING, "Mission: upload in progress")
            return
        self._clear(reply, sender)

    def _clear(self, reply: Reply, sender: tuple[int, int]) -> None:
        res = self.core.clear_mission()
        if not res.ok:
            self._ack(reply, sender, Result.DENIED)
            self.on_text(MAV_SEVERITY_WARNING, res.reason)
            return
        self._done = None
        self._save(self.core.mission)
        self._ack(reply, sender, Result.ACCEPTED)

    def _on_set_current(self, msg: Any, reply: Reply) -> None:
        """No ACK in the protocol: the answer is MISSION_CURRENT (sent even when the item did not change);
        a refusal is a STATUSTEXT."""
        res = self.core.set_mission_current(msg.seq + self._off)
        if not res.ok:
            self.on_text(MAV_SEVERITY_WARNING, res.reason)
            return
        self._send_current()

    # -- helpers ----------------------------------------------------------------------------------------
    def _note_form(self, sender: tuple[int, int], legacy: bool) -> bool:
        """Remember whether ``sender`` last used the float messages (it is asked with MISSION_REQUEST then)."""
        if legacy:
            self._legacy.add(sender)
        else:
            self._legacy.discard(sender)
        return legacy

    def _save(self, mission: Mission) -> None:
        if self.store is None:
            return
        try:
            self.store.save(mission)
        except OSError as exc:
            self.on_text(MAV_SEVERITY_WARNING, f"saving {self.store.path.name} failed: {exc}"[:100])

    def _ack(
        self, reply: Reply, to: tuple[int, int], result: int, kind: int = MISSION_TYPE_MISSION, opaque: int = 0
    ) -> None:
        self._frame(reply, MAV.MAVLink_mission_ack_message, (to[0], to[1], int(result), kind), _U32.pack(opaque))

    @staticmethod
    def _frame(reply: Reply, cls: Any, fields: tuple, extension: bytes) -> None:
        """``cls`` with ``fields`` and the extension bytes the dialect lacks (``extended_frame``), via the outbox."""
        spec = WireSpec.of(cls)
        assert spec is not None  # mission messages have no array fields
        mav = reply.mav
        buf = extended_frame(spec, mav.seq, mav.srcSystem, mav.srcComponent, fields, extension, mav.signing)
        reply.frame(reply.outbox.sent(buf))


def _sender(msg: Any) -> tuple[int, int]:
    return msg.get_srcSystem(), msg.get_srcComponent()
