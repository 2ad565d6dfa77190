"""COMMAND_LONG / COMMAND_INT handling (MAVLink Command Protocol).

Every received copy of a command addressed to us (or broadcast) gets exactly one COMMAND_ACK, addressed to
its sender; duplicates are answered again (the protocol's retransmission relies on it). Unknown commands get
MAV_RESULT_UNSUPPORTED; refusals get DENIED (or FAILED when accepted but not carried out) with a STATUSTEXT
that says why. Parameter meanings follow the MAVLink common.xml definitions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from autopilot.core.flight import FlightCore, Severity
from autopilot.core.records import CommandResult, Mode
from autopilot.wire.dialect import MAV, PROTOCOL_VERSION_ID, msg_name

from .downlink import Downlink
from .outbox import Outbox, Reply
from .streams import DEFAULT_RATES_HZ, HEARTBEAT_HZ, StreamTables

FORCE_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2: force (bypass checks)
MODE_LIST = ", ".join(f"{m.name} {int(m)}" for m in Mode)  # for refusals: the modes there are, with their numbers


@dataclass(frozen=True)
class Command:
    command: int
    p: tuple  # param1..param7 as floats; for COMMAND_INT, p[4], p[5] are x, y (int, degE7) and p[6] is z
    frame: int | None  # COMMAND_INT's frame, None for COMMAND_LONG
    src_system: int
    src_component: int


ACCEPTED, DENIED, UNSUPPORTED, FAILED = (
    MAV.MAV_RESULT_ACCEPTED,
    MAV.MAV_RESULT_DENIED,
    MAV.MAV_RESULT_UNSUPPORTED,
    MAV.MAV_RESULT_FAILED,
)

RELATIVE_FRAMES = {MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV.MAV_FRAME_LOCAL_NED}
AMSL_FRAMES = {MAV.MAV_FRAME_GLOBAL, MAV.MAV_FRAME_GLOBAL_INT}


def _unset(x: float) -> bool:
    return isinstance(x, float) and math.isnan(x)


class CommandHandler:
    """Maps each command to a handler returning (MAV_RESULT, reason); answers go out through the request's
    :class:`~.outbox.Reply`.

    Collaborators: the flight core (commands), the per-link rate tables (message intervals), the downlink (messages
    asked for), the outbox (PROTOCOL_VERSION framing), the control rate (the fastest stream) and a callback that
    asks the process to reboot or shut down."""

    def __init__(
        self,
        core: FlightCore,
        streams: StreamTables,
        downlink: Downlink,
        outbox: Outbox,
        rate_hz: float,
        request_reboot: Callable[[bool], None],
    ) -> None:
        self.core = core
        self.streams = streams
        self.downlink = downlink
        self.outbox = outbox
        self.rate_hz = rate_hz
        self.request_reboot = request_reboot
        self.table: dict[int, Callable[[Command, Reply], tuple[int, str]]] = {
            MAV.MAV_CMD_COMPONENT_ARM_DISARM: self.arm_disarm,
            MAV.MAV_CMD_NAV_TAKEOFF: self.takeoff,
            MAV.MAV_CMD_NAV_LAND: self.land,
            MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH: self.return_to_launch,
            MAV.MAV_CMD_DO_SET_MODE: self.set_mode,
            MAV.MAV_CMD_DO_CHANGE_ALTITUDE: self.change_altitude,
            MAV.MAV_CMD_DO_REPOSITION: self.reposition,
            MAV.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            MAV.MAV_CMD_GET_MESSAGE_INTERVAL: self.get_message_interval,
            MAV.MAV_CMD_REQUEST_MESSAGE: self.request_message,
            MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self.request_capabilities,
            MAV.MAV_CMD_REQUEST_PROTOCOL_VERSION: self.request_protocol_version,
            MAV.MAV_CMD_GET_HOME_POSITION: self.get_home_position,
            MAV.MAV_CMD_PREFLIGHT_CALIBRATION: self.calibration,
            MAV.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: self.reboot,
            MAV.MAV_CMD_MISSION_START: self.mission_start,
            MAV.MAV_CMD_DO_SET_MISSION_CURRENT: self.set_mission_current,
        }

    # -- dispatch --------------------------------------------------------------------------------------
    def handle(self, cmd: Command, reply: Reply) -> tuple[int, str]:
        fn = self.table.get(cmd.command)
        if fn is None:
            return UNSUPPORTED, ""
        try:
            return fn(cmd, reply)
        except Exception as exc:  # a handler bug must not take the vehicle down
            return FAILED, f"command {cmd.command} failed: {type(exc).__name__}"

    @staticmethod
    def _result(res: CommandResult) -> tuple[int, str]:
        if res.ok:
            return ACCEPTED, ""
        return (FAILED if res.failed else DENIED), res.reason

    def _relative_alt(self, alt: float, frame: int | None) -> tuple[float | None, str]:
        """Altitude above home from a command's altitude and frame; (None, reason) when it cannot be used."""
        if not math.isfinite(alt):
            return None, "altitude must be finite"
        if frame is None or frame in RELATIVE_FRAMES:
            return alt, ""
        if frame in AMSL_FRAMES:
            home = self.core.home_amsl_m
            if not math.isfinite(home):
                return None, "home altitude not known yet"
            return alt - home, ""
        return None, f"frame {frame} not supported for altitude"

    # -- handlers ------------------------------------------------------------------------------------
    def arm_disarm(self, c: Command, reply: Reply) -> tuple[int, str]:
        arm, force = c.p[0], c.p[1] == FORCE_MAGIC
        if arm == 1.0:
            return self._result(self.core.arm(force))
        if arm == 0.0:
            return self._result(self.core.disarm(force))
        return DENIED, "Arm: param1 must be 0 or 1"

    def takeoff(self, c: Command, reply: Reply) -> tuple[int, str]:
        alt = c.p[6]
        if _unset(alt) or alt == 0.0:
            return self._result(self.core.takeoff(None))
        rel, why = self._relative_alt(alt, c.frame)
        if rel is None:
            return DENIED, "Takeoff: " + why
        return self._result(self.core.takeoff(rel))

    def land(self, c: Command, reply: Reply) -> tuple[int, str]:
        return self._result(self.core.land())

    def return_to_launch(self, c: Command, reply: Reply) -> tuple[int, str]:
        # MAV_CMD_NAV_RETURN_TO_LAUNCH (MAVSDK's return_to_launch): ArduCopter switches to RTL.
        return self._result(self.core.set_mode(Mode.RTL))

    def set_mode(self, c: Command, reply: Reply) -> tuple[int, str]:
        base, custom = c.p[0], c.p[1]
        if not (math.isfinite(base) and math.isfinite(custom)):
            return DENIED, "Mode: parameters must be finite"
        if not int(base) & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return DENIED, f"Mode: only custom modes ({MODE_LIST})"
        if int(custom) not in {m.value for m in Mode}:
            return DENIED, f"Mode: {int(custom)} unknown ({MODE_LIST})"
        return self._result(self.core.set_mode(int(custom)))

    def change_altitude(self, c: Command, reply: Reply) -> tuple[int, str]:
        frame = int(c.p[1]) if math.isfinite(c.p[1]) else -1
        rel, why = self._relative_alt(c.p[0], frame)
        if rel is None:
            return DENIED, "Altitude: " + why
        return self._result(self.core.set_target_alt(rel))

    def reposition(self, c: Command, reply: Reply) -> tuple[int, str]:
        alt = c.p[6]
        if _unset(alt):
            return ACCEPTED, ""  # altitude unchanged; we have no horizontal axis
        frame = c.frame if c.frame is not None else MAV.MAV_FRAME_GLOBAL
        rel, why = self._relative_alt(alt, frame)
        if rel is None:
            return DENIED, "Reposition: " + why
        return self._result(self.core.set_target_alt(rel))

    def mission_start(self, c: Command, reply: Reply) -> tuple[int, str]:
        # MAV_CMD_MISSION_START: param1 first item, param2 last item (0: from the current item / to the end).
        first, last = c.p[0], c.p[1]
        if not (math.isfinite(first) and math.isfinite(last)):
            return DENIED, "Mission start: items must be finite"
        return self._result(self.core.mission_start(int(first), int(last)))

    def set_mission_current(self, c: Command, reply: Reply) -> tuple[int, str]:
        # MAV_CMD_DO_SET_MISSION_CURRENT: param1 the item (-1: no change); param2 1 resets the mission (jump counters
        # and a completed state), not supported here.
        seq, reset = c.p[0], c.p[1]
        if not math.isfinite(seq) or seq < -1:
            return DENIED, "Mission current: item must be -1 or an item number"
        if reset == 1.0:
            return DENIED, "Mission current: reset (param2 1) not supported"
        if seq == -1:
            return ACCEPTED, ""
        return self._result(self.core.set_mission_current(int(seq)))

    def set_message_interval(self, c: Command, reply: Reply) -> tuple[int, str]:
        mid, interval = c.p[0], c.p[1]
        if not (math.isfinite(mid) and math.isfinite(interval)):
            return DENIED, "Interval: parameters must be finite"
        name = msg_name(int(mid))
        if name is None or name not in DEFAULT_RATES_HZ:
            return DENIED, f"Interval: message {int(mid)} is not streamed"
        for streams in self.streams.for_request(reply.link):
            if interval == 0:
                streams.reset_to_default(name)
            elif interval < 0:
                streams.set_rate(name, 0.0)
            else:
                streams.set_rate(name, min(1e6 / interval, self.rate_hz))
        return ACCEPTED, ""

    def get_message_interval(self, c: Command, reply: Reply) -> tuple[int, str]:
        name = msg_name(int(c.p[0])) if math.isfinite(c.p[0]) else None
        if name is None:
            return DENIED, "Interval: unknown message"
        tables = self.streams.for_request(reply.link)
        if name == "HEARTBEAT":
            interval = int(1e6 / HEARTBEAT_HZ)  # not a stream: the scheduler sends it
        else:
            interval = tables[0].interval_us(name) if tables else -1
        reply(reply.mav.message_interval_encode(int(c.p[0]), interval))
        return ACCEPTED, ""

    def request_message(self, c: Command, reply: Reply) -> tuple[int, str]:
        if not math.isfinite(c.p[0]):
            return DENIED, "Request: message id must be finite"
        mid = int(c.p[0])
        if mid == PROTOCOL_VERSION_ID:
            return self.request_protocol_version(c, reply)
        name = msg_name(mid)
        msg = self.downlink.build(name) if name else None
        if msg is None:
            return DENIED, f"Request: message {mid} not available"
        reply(msg)
        return ACCEPTED, ""

    def request_capabilities(self, c: Command, reply: Reply) -> tuple[int, str]:
        if c.p[0] != 1.0:
            return ACCEPTED, ""
        reply(self.downlink.build("AUTOPILOT_VERSION"))
        return ACCEPTED, ""

    def request_protocol_version(self, c: Command, reply: Reply) -> tuple[int, str]:
        reply.frame(self.outbox.protocol_version())
        return ACCEPTED, ""

    def get_home_position(self, c: Command, reply: Reply) -> tuple[int, str]:
        reply(self.downlink.build("HOME_POSITION"))
        return ACCEPTED, ""

    def calibration(self, c: Command, reply: Reply) -> tuple[int, str]:
        p = c.p
        if not all(math.isfinite(x) for x in p):
            return DENIED, "Calibration: parameters must be finite"
        if p[2] == 1.0 and all(x == 0.0 for i, x in enumerate(p) if i != 2):
            return self._result(self.core.rezero_baro())
        if all(x == 0.0 for x in p):
            return ACCEPTED, ""
        return UNSUPPORTED, "Calibration: only the barometer (param3 = 1)"

    def reboot(self, c: Command, reply: Reply) -> tuple[int, str]:
        what = c.p[0]
        if what == 0.0:
            return ACCEPTED, ""
        if what not in (1.0, 2.0):
            return UNSUPPORTED, "Reboot: param1 must be 1 (reboot) or 2 (shutdown)"
        if self.core.armed:
            return DENIED, "Reboot: disarm first"
        self.request_reboot(what == 2.0)
        return ACCEPTED, ""


class ScriptRunner:
    """Scripted commands (``--script``) run at their vehicle time through the normal command handler; their
    answers go to every link, and each result is reported by a STATUSTEXT."""

    def __init__(self, script: list, commands: CommandHandler, outbox: Outbox) -> None:
        self.pending = sorted(script, key=lambda tc: tc[0])
        self.commands = commands
        self.outbox = outbox
        self.reply = outbox.reply_to(None)

    def __bool__(self) -> bool:
        return bool(self.pending)

    def run(self, vehicle_time_s: float) -> None:
        while self.pending and self.pending[0][0] <= vehicle_time_s + 1e-9:
            _t, cmd = self.pending.pop(0)
            result, reason = self.commands.handle(cmd, self.reply)
            self.outbox.statustext(
                Severity.INFO if result == MAV.MAV_RESULT_ACCEPTED else Severity.WARNING,
                f"script cmd {cmd.command}: result {result}" + (f" ({reason})" if reason else ""),
            )
