"""Ground-station side of the autopilot: dispatches received messages and answers each on its own link.

Handled here: HEARTBEAT (GCS presence), COMMAND_LONG / COMMAND_INT (via :mod:`.commands`), SET_MODE,
REQUEST_DATA_STREAM, SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT (altitude in GUIDED), the mission
protocol's empty answers, MAVLink FTP (NAK so clients fall back to the parameter protocol), TIMESYNC and
PING. Parameter messages go to the parameter service.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

from autopilot.core.flight import Mode, Severity
from autopilot.wire.dialect import MAV

from .commands import Command, CommandHandler
from .telemetry import DATA_STREAM_GROUPS

if TYPE_CHECKING:  # pragma: no cover
    from .links import Link
    from .vehicle import Vehicle

FTP_OPCODE_NAK = 129
FTP_ERR_UNKNOWN_COMMAND = 7  # MAVLink FTP "UnknownCommand": the service is not provided
POS_Z_IGNORED = 0b100  # POSITION_TARGET_TYPEMASK_Z_IGNORE
LOCAL_FRAMES = {MAV.MAV_FRAME_LOCAL_NED: False, MAV.MAV_FRAME_LOCAL_OFFSET_NED: True}


class GcsService:
    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        self.commands = CommandHandler(vehicle)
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
            "MISSION_REQUEST_LIST": self.on_mission_request_list,
            "MISSION_CLEAR_ALL": self.on_mission_clear_all,
            "MISSION_COUNT": self.on_mission_count,
            "MISSION_ACK": lambda msg, link: None,
            "FILE_TRANSFER_PROTOCOL": self.on_ftp,
            "TIMESYNC": self.on_timesync,
            "PING": self.on_ping,
            "SETUP_SIGNING": self.on_setup_signing,
        }

    # -- addressing ----------------------------------------------------------------------------------
    def for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.v.sysid) and tc in (0, self.v.compid)

    def handle(self, msg, link: Link) -> None:
        if msg.get_srcSystem() == self.v.sysid and msg.get_srcComponent() == self.v.compid:
            return  # our own echo
        fn = self.handlers.get(msg.get_type())
        if fn is not None:
            if fn is self.on_heartbeat or self.for_us(msg):
                fn(msg, link)
            return
        self.v.params_service_handle(msg, link)

    def _reply(self, link: Link, msg) -> None:
        self.v.send_on(link, msg)

    # -- messages ------------------------------------------------------------------------------------
    def on_heartbeat(self, msg, link) -> None:
        if msg.type == MAV.MAV_TYPE_GCS:
            self.last_gcs_heartbeat_wall = time.monotonic()
            self.gcs_sysids.add(msg.get_srcSystem())

    def _ack(self, link, msg, command: int, result: int, reason: str) -> None:
        ack = self.v.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        self._reply(link, ack)
        if reason:
            self.v.statustext(Severity.WARNING, reason)

    def on_command_long(self, msg, link) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._run(Command(msg.command, p, None, msg.get_srcSystem(), msg.get_srcComponent()), msg, link)

    def on_command_int(self, msg, link) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._run(Command(msg.command, p, msg.frame, msg.get_srcSystem(), msg.get_srcComponent()), msg, link)

    def _run(self, cmd: Command, msg, link) -> None:
        self.v.requester_link = link
        try:
            result, reason = self.commands.handle(cmd)
        finally:
            self.v.requester_link = None
        self._ack(link, msg, cmd.command, result, reason)

    def on_set_mode(self, msg, link) -> None:
        if msg.target_system != self.v.sysid:
            return
        if not msg.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.v.statustext(Severity.WARNING, "Mode: only custom modes are supported")
            return
        res = self.v.core.set_mode(msg.custom_mode)
        if not res.ok:
            self.v.statustext(Severity.WARNING, res.reason)
        # ArduPilot answers the legacy SET_MODE with a COMMAND_ACK for MAV_CMD_DO_SET_MODE.
        self._ack(link, msg, MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_RESULT_ACCEPTED if res.ok else MAV.MAV_RESULT_DENIED, "")

    def on_request_data_stream(self, msg, link) -> None:
        names = []
        if msg.req_stream_id == MAV.MAV_DATA_STREAM_ALL:
            for group in DATA_STREAM_GROUPS.values():
                names.extend(group)
        else:
            names.extend(DATA_STREAM_GROUPS.get(msg.req_stream_id, ()))
        streams = self.v.own_streams(link)
        for name in set(names):
            streams.set_rate(name, float(msg.req_message_rate) if msg.start_stop else 0.0)

    def _guided_alt(self, alt_m: float, what: str) -> None:
        if self.v.core.mode != Mode.GUIDED:
            self.v.statustext(Severity.WARNING, f"{what}: needs GUIDED", rate_limited=True)
            return
        res = self.v.core.set_target_alt(alt_m)
        if not res.ok:
            self.v.statustext(Severity.WARNING, f"{what}: {res.reason}", rate_limited=True)

    def on_target_local(self, msg, link) -> None:
        if msg.type_mask & POS_Z_IGNORED:
            return
        if msg.coordinate_frame not in LOCAL_FRAMES or not math.isfinite(msg.z):
            self.v.statustext(Severity.WARNING, "Target: frame or z not usable", rate_limited=True)
            return
        alt = -msg.z
        if LOCAL_FRAMES[msg.coordinate_frame]:
            alt += self.v.core.estimate.alt_m
        self._guided_alt(alt, "Target")

    def on_target_global(self, msg, link) -> None:
        if msg.type_mask & POS_Z_IGNORED:
            return
        if not math.isfinite(msg.alt):
            self.v.statustext(Severity.WARNING, "Target: altitude not finite", rate_limited=True)
            return
        if msg.coordinate_frame in (MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT):
            alt = msg.alt
        elif msg.coordinate_frame in (MAV.MAV_FRAME_GLOBAL_INT, MAV.MAV_FRAME_GLOBAL):
            home = self.v.core.home_amsl_m
            if not math.isfinite(home):
                self.v.statustext(Severity.WARNING, "Target: home altitude not known", rate_limited=True)
                return
            alt = msg.alt - home
        else:
            self.v.statustext(Severity.WARNING, f"Target: frame {msg.coordinate_frame} unsupported", rate_limited=True)
            return
        self._guided_alt(alt, "Target")

    def on_mission_request_list(self, msg, link) -> None:
        # No missions are stored; QGroundControl's connect sequence needs the empty count for each type.
        self._reply(
            link,
            self.v.mav.mission_count_encode(
                msg.get_srcSystem(), msg.get_srcComponent(), 0, getattr(msg, "mission_type", 0)
            ),
        )

    def on_mission_clear_all(self, msg, link) -> None:
        self._reply(
            link,
            self.v.mav.mission_ack_encode(
                msg.get_srcSystem(), msg.get_srcComponent(), MAV.MAV_MISSION_ACCEPTED, getattr(msg, "mission_type", 0)
            ),
        )

    def on_mission_count(self, msg, link) -> None:
        self._reply(
            link,
            self.v.mav.mission_ack_encode(
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                MAV.MAV_MISSION_UNSUPPORTED,
                getattr(msg, "mission_type", 0),
            ),
        )

    def on_ftp(self, msg, link) -> None:
        payload = bytes(msg.payload)
        seq = int.from_bytes(payload[0:2], "little") if len(payload) >= 2 else 0
        session = payload[2] if len(payload) > 2 else 0
        req_opcode = payload[3] if len(payload) > 3 else 0
        # Header: seq(2) session(1) opcode(1) size(1) req_opcode(1) burst_complete(1) padding(1) offset(4).
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2] = session
        reply[3] = FTP_OPCODE_NAK
        reply[4] = 1
        reply[5] = req_opcode
        reply[12] = FTP_ERR_UNKNOWN_COMMAND
        self._reply(
            link, self.v.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply))
        )

    def on_timesync(self, msg, link) -> None:
        if msg.tc1 != 0:
            return  # a reply to someone's request, not ours to answer
        now_ns = int(self.v.vehicle_time_s * 1e9)
        self._reply(link, self.v.mav.timesync_encode(now_ns, msg.ts1))

    def on_ping(self, msg, link) -> None:
        if msg.target_system != 0:
            return  # a response, not a request
        self._reply(link, self.v.mav.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    def on_setup_signing(self, msg, link) -> None:
        ok, text = self.v.setup_signing(bytes(msg.secret_key))
        self.v.statustext(Severity.NOTICE if ok else Severity.WARNING, text)
