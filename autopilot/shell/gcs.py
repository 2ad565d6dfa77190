"""Ground-station side of the autopilot: dispatches received messages and answers each on its own link.

Handled here: HEARTBEAT (GCS presence), COMMAND_LONG / COMMAND_INT (via :mod:`.commands`), SET_MODE,
REQUEST_DATA_STREAM, SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT (altitude in GUIDED), TIMESYNC and PING.
Parameter messages go to the parameter service, MAVLink FTP to the FTP service, the mission protocol to the mission
service.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from autopilot.core.flight import FlightCore, Mode, Severity
from autopilot.core.params import ParamSet
from autopilot.core.records import Failsafe
from autopilot.wire.dialect import MAV

from .commands import Command, CommandHandler
from .ftp import FtpService
from .mission_service import MESSAGES as MISSION_MESSAGES
from .mission_service import MissionService
from .outbox import Reply
from .param_service import ParamService
from .streams import DATA_STREAM_GROUPS, StreamTables

Text = Callable[..., None]  # statustext(severity, text, rate_limited=False)

POS_Z_IGNORED = 0b100  # POSITION_TARGET_TYPEMASK_Z_IGNORE
LOCAL_FRAMES = {MAV.MAV_FRAME_LOCAL_NED: False, MAV.MAV_FRAME_LOCAL_OFFSET_NED: True}


class GcsService:
    """Dispatches each message from a ground station and answers it through the :class:`~.outbox.Reply` it
    came with.

    Collaborators, all explicit: our identity, the flight core, the command handler, the parameter service, the
    per-link rate tables, the vehicle clock (TIMESYNC), the wall clock (GCS presence), a STATUSTEXT callable, a
    signing callable (``set_signing_key(key) -> (ok, text)``), the parameter table (FS_GCS_*), what to do
    when the GCS failsafe starts, the FTP service and the mission service."""

    def __init__(
        self,
        sysid: int,
        compid: int,
        core: FlightCore,
        commands: CommandHandler,
        params: ParamService,
        streams: StreamTables,
        vehicle_time: Callable[[], float],
        wall_time: Callable[[], float],
        text: Text,
        set_signing_key: Callable[[bytes], tuple[bool, str]],
        table: ParamSet,
        on_gcs_lost: Callable[[], None],
        ftp: FtpService,
        missions: MissionService,
    ) -> None:
        self.sysid, self.compid = sysid, compid
        self.core = core
        self.commands = commands
        self.params = params
        self.streams = streams
        self.vehicle_time = vehicle_time
        self.wall_time = wall_time
        self.text = text
        self.set_signing_key = set_signing_key
        self.table = table
        self.on_gcs_lost = on_gcs_lost  # report the failsafe at once (a HEARTBEAT showing CRITICAL)
        self.ftp = ftp
        self.missions = missions
        self.last_gcs_heartbeat_wall: float | None = None
        self.gcs_sysids: set[int] = set()
        self.handlers = {
            "HEARTBEAT": self.on_heartbeat,
            "COMMAND_LONG": self.on_command_long,
            "COMMAND_INT": self.on_command_int,
            "SET_MODE": self.on_set_mode,
            "REQUEST_DATA_STREAM": self.on_request_data_stream,
            "SET_POSITION_TARGET_LOCAL_NED": self.on_target_local,
            "SET_POSITION_TARGET_GLOBAL_INT": self.on_target_global,
            "FILE_TRANSFER_PROTOCOL": ftp.handle,
            "TIMESYNC": self.on_timesync,
            "PING": self.on_ping,
            "SETUP_SIGNING": self.on_setup_signing,
        } | dict.fromkeys(MISSION_MESSAGES, missions.handle)

    # -- addressing ----------------------------------------------------------------------------------
    def for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def handle(self, msg: Any, reply: Reply) -> None:
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
            return  # our own echo
        fn = self.handlers.get(msg.get_type())
        if fn is not None:
            if fn == self.on_heartbeat or self.for_us(msg):
                fn(msg, reply)
            return
        self.params.handle(msg, reply, reply.outbox.broadcast)

    # -- messages ------------------------------------------------------------------------------------
    def on_heartbeat(self, msg: Any, reply: Reply) -> None:
        if msg.type == MAV.MAV_TYPE_GCS:
            self.last_gcs_heartbeat_wall = self.wall_time()
            self.gcs_sysids.add(msg.get_srcSystem())

    def check_link(self) -> None:
        """Wall-clock task: the GCS heartbeat-loss failsafe, armed only once a GCS has been heard (FS_GCS_*)."""
        last = self.last_gcs_heartbeat_wall
        if last is None:
            return
        lost = self.wall_time() - last > self.table["FS_GCS_TIMEOUT"]
        action = int(self.table["FS_GCS_ENABLE"])
        active = bool(self.core.failsafes & Failsafe.GCS)
        if lost and action and not active:
            self.core.gcs_lost(action)
            self.on_gcs_lost()
        elif not lost and active:
            self.core.gcs_regained()

    def _ack(self, reply: Reply, msg: Any, command: int, result: int, reason: str) -> None:
        ack = reply.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        reply(ack)
        if reason:
            self.text(Severity.WARNING, reason)

    def on_command_long(self, msg: Any, reply: Reply) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._run(Command(msg.command, p, None, msg.get_srcSystem(), msg.get_srcComponent()), msg, reply)

    def on_command_int(self, msg: Any, reply: Reply) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._run(Command(msg.command, p, msg.frame, msg.get_srcSystem(), msg.get_srcComponent()), msg, reply)

    def _run(self, cmd: Command, msg: Any, reply: Reply) -> None:
        result, reason = self.commands.handle(cmd, reply)
        self._ack(reply, msg, cmd.command, result, reason)

    def on_set_mode(self, msg: Any, reply: Reply) -> None:
        if msg.target_system != self.sysid:
            return
        if not msg.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.text(Severity.WARNING, "Mode: only custom modes are supported")
            return
        res = self.core.set_mode(msg.custom_mode)
        if not res.ok:
            self.text(Severity.WARNING, res.reason)
        # ArduPilot answers the legacy SET_MODE with a COMMAND_ACK for MAV_CMD_DO_SET_MODE.
        self._ack(reply, msg, MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_RESULT_ACCEPTED if res.ok else MAV.MAV_RESULT_DENIED, "")

    def on_request_data_stream(self, msg: Any, reply: Reply) -> None:
        names = []
        if msg.req_stream_id == MAV.MAV_DATA_STREAM_ALL:
            for group in DATA_STREAM_GROUPS.values():
                names.extend(group)
        else:
            names.extend(DATA_STREAM_GROUPS.get(msg.req_stream_id, ()))
        streams = self.streams.own(reply.link)
        for name in set(names):
            streams.set_rate(name, float(msg.req_message_rate) if msg.start_stop else 0.0)

    def _guided_alt(self, alt_m: float, what: str) -> None:
        if self.core.mode != Mode.GUIDED:
            self.text(Severity.WARNING, f"{what}: needs GUIDED", rate_limited=True)
            return
        res = self.core.set_target_alt(alt_m)
        if not res.ok:
            self.text(Severity.WARNING, f"{what}: {res.reason}", rate_limited=True)

    def on_target_local(self, msg: Any, reply: Reply) -> None:
        if msg.type_mask & POS_Z_IGNORED:
            return
        if msg.coordinate_frame not in LOCAL_FRAMES or not math.isfinite(msg.z):
            self.text(Severity.WARNING, "Target: frame or z not usable", rate_limited=True)
            return
        alt = -msg.z
        if LOCAL_FRAMES[msg.coordinate_frame]:
            alt += self.core.estimate.alt_m
        self._guided_alt(alt, "Target")

    def on_target_global(self, msg: Any, reply: Reply) -> None:
        if msg.type_mask & POS_Z_IGNORED:
            return
        if not math.isfinite(msg.alt):
            self.text(Severity.WARNING, "Target: altitude not finite", rate_limited=True)
            return
        if msg.coordinate_frame in (MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT):
            alt = msg.alt
        elif msg.coordinate_frame in (MAV.MAV_FRAME_GLOBAL_INT, MAV.MAV_FRAME_GLOBAL):
            home = self.core.home_amsl_m
            if not math.isfinite(home):
                self.text(Severity.WARNING, "Target: home altitude not known", rate_limited=True)
                return
            alt = msg.alt - home
        else:
            self.text(Severity.WARNING, f"Target: frame {msg.coordinate_frame} unsupported", rate_limited=True)
            return
        self._guided_alt(alt, "Target")

    def on_timesync(self, msg: Any, reply: Reply) -> None:
        if msg.tc1 != 0:
            return  # a reply to someone's request, not ours to answer
        now_ns = int(self.vehicle_time() * 1e9)
        reply(reply.mav.timesync_encode(now_ns, msg.ts1))

    def on_ping(self, msg: Any, reply: Reply) -> None:
        if msg.target_system != 0:
            return  # a response, not a request
        reply(reply.mav.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    def on_setup_signing(self, msg: Any, reply: Reply) -> None:
        if self.core.armed:
            ok, text = False, "Signing: disarm first"
        else:
            ok, text = self.set_signing_key(bytes(msg.secret_key))
        self.text(Severity.NOTICE if ok else Severity.WARNING, text)
