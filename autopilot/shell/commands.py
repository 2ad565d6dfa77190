"""The Command Protocol (MAVLink "Command Protocol"): COMMAND_LONG, COMMAND_INT and the legacy SET_MODE.

Each message is decoded once into a :class:`Command`, its parameters checked once by the command's handler, and the
flight core decides. Every received copy of a command addressed to us (or broadcast) gets exactly one COMMAND_ACK,
addressed to its sender; duplicates are answered again (the protocol's retransmission relies on it). Unknown commands
get MAV_RESULT_UNSUPPORTED; refusals get DENIED (or FAILED when accepted but not carried out) with a STATUSTEXT that
says why. Parameter meanings follow the MAVLink common.xml definitions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

from autopilot.core.flight import FlightCore, Severity
from autopilot.core.mode_table import ARDUCOPTER_MODES, ModeTable, px4_custom_mode
from autopilot.core.records import CommandResult, Mode
from autopilot.wire.dialect import MAV, PROTOCOL_VERSION_ID, msg_name

from .downlink import Downlink
from .frames import COMMAND_FRAMES, FrameProblem, alt_above_home
from .identity import DEFAULT_IDENTITY, Identity
from .outbox import Reply
from .streams import DEFAULT_RATES_HZ, HEARTBEAT_HZ, StreamTables

FORCE_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2: force (bypass checks)
MODE_LIST = ARDUCOPTER_MODES.listing()  # for refusals: the modes there are, with their numbers
REPOSITION_CHANGE_MODE = 1  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (DO_REPOSITION param2)


@dataclass(frozen=True)
class Command:
    command: int
    p: tuple  # param1..param7 as floats; for COMMAND_INT, p[4], p[5] are x, y (int, degE7) and p[6] is z
    frame: int | None  # COMMAND_INT's frame, None for COMMAND_LONG
    src_system: int
    src_component: int

    @classmethod
    def from_long(cls, msg: Any) -> Command:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return cls(msg.command, p, None, msg.get_srcSystem(), msg.get_srcComponent())

    @classmethod
    def from_int(cls, msg: Any) -> Command:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        return cls(msg.command, p, msg.frame, msg.get_srcSystem(), msg.get_srcComponent())


Result = tuple[int, str]  # (MAV_RESULT, the reason for a refusal, "" otherwise)
Handler = Callable[[Command, Reply], Result]

ACCEPTED, DENIED, UNSUPPORTED, FAILED = (
    MAV.MAV_RESULT_ACCEPTED,
    MAV.MAV_RESULT_DENIED,
    MAV.MAV_RESULT_UNSUPPORTED,
    MAV.MAV_RESULT_FAILED,
)
FRAME_WORDS = {  # a command's altitude refusals
    FrameProblem.NOT_FINITE: "altitude must be finite",
    FrameProblem.NO_HOME: "home altitude not known yet",
}


class ModeProblem(Enum):
    NONE = 0
    NOT_CUSTOM = 1  # a base mode: we have custom modes only
    UNKNOWN = 2  # a custom mode number that names none of ours


def mode_problem(base_mode: int, custom_mode: int, modes: ModeTable = ARDUCOPTER_MODES) -> ModeProblem:
    """The one check of a mode request (SET_MODE and MAV_CMD_DO_SET_MODE): does it name a mode of the identity's
    table? Whether the mode may be entered now the core decides."""
    if not base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return ModeProblem.NOT_CUSTOM
    if modes.mode_of(custom_mode) is None:
        return ModeProblem.UNKNOWN
    return ModeProblem.NONE


def command_mode_words(modes: ModeTable) -> dict[ModeProblem, str]:
    """How MAV_CMD_DO_SET_MODE has always worded a refusal ({} is the mode number), with the table's modes."""
    listing = modes.listing()
    return {
        ModeProblem.NOT_CUSTOM: f"Mode: only custom modes ({listing})",
        ModeProblem.UNKNOWN: "Mode: {} unknown (" + listing + ")",
    }


COMMAND_MODE_WORDS = command_mode_words(ARDUCOPTER_MODES)
SET_MODE_WORDS = {
    ModeProblem.NOT_CUSTOM: "Mode: only custom modes are supported",
    ModeProblem.UNKNOWN: "unknown mode {}",
}


def _command_frame(frame: int | None) -> int:
    return MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT if frame is None else frame  # COMMAND_LONG: above home


class CommandHandler:
    """Maps each command to a handler returning (MAV_RESULT, reason); answers go out through the request's
    :class:`~.outbox.Reply`, refusals' reasons through ``text``.

    Collaborators: the flight core (commands), the per-link rate tables (message intervals), the downlink (messages
    asked for, PROTOCOL_VERSION framing), the control rate (the fastest stream), a callback that asks the process to
    reboot or shut down, the STATUSTEXT callable, the handlers of commands served elsewhere
    (MAV_CMD_INJECT_FAILURE) and the identity (its mode numbers; under PX4 its command conventions: DO_SET_MODE's
    main and sub mode in param2 and param3, NAV_TAKEOFF's altitude AMSL, DO_REPOSITION's change of mode)."""

    def __init__(
        self,
        core: FlightCore,
        streams: StreamTables,
        downlink: Downlink,
        rate_hz: float,
        request_reboot: Callable[[bool], None],
        text: Callable[..., None],
        served_elsewhere: Mapping[int, Handler] | None = None,
        identity: Identity = DEFAULT_IDENTITY,
    ) -> None:
        self.core = core
        self.px4 = identity is Identity.PX4
        self.modes = identity.modes
        self.mode_words = command_mode_words(self.modes)
        self.streams = streams
        self.downlink = downlink
        self.rate_hz = rate_hz
        self.request_reboot = request_reboot
        self.text = text
        self.table: Mapping[int, Handler] = {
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
        } | dict(served_elsewhere or {})

    def handlers(self) -> dict[str, Callable[[Any, Reply], None]]:
        """The messages this service answers, for the inbound router."""
        return {"COMMAND_LONG": self.on_command_long, "COMMAND_INT": self.on_command_int, "SET_MODE": self.on_set_mode}

    # -- messages ------------------------------------------------------------------------------------
    def on_command_long(self, msg: Any, reply: Reply) -> None:
        self.answer(Command.from_long(msg), reply)

    def on_command_int(self, msg: Any, reply: Reply) -> None:
        self.answer(Command.from_int(msg), reply)

    def answer(self, cmd: Command, reply: Reply) -> None:
        """One COMMAND_ACK to the command's sender, then the reason of a refusal."""
        result, reason = self.handle(cmd, reply)
        self._ack(reply, cmd.command, result, cmd.src_system, cmd.src_component)
        if reason:
            self.text(Severity.WARNING, reason)

    def on_set_mode(self, msg: Any, reply: Reply) -> None:
        """The legacy SET_MODE: the reason first, then (ArduPilot's answer) a COMMAND_ACK for MAV_CMD_DO_SET_MODE;
        a request for a base mode is refused with a text only."""
        if msg.target_system == 0:
            return  # SET_MODE names its vehicle: a broadcast is not a mode change (the router checked the rest)
        problem = mode_problem(msg.base_mode, msg.custom_mode, self.modes)
        if problem is ModeProblem.NOT_CUSTOM:
            self.text(Severity.WARNING, SET_MODE_WORDS[problem])
            return
        if problem is ModeProblem.UNKNOWN:
            res = CommandResult(False, SET_MODE_WORDS[problem].format(msg.custom_mode))
        else:
            res = self.core.set_mode(msg.custom_mode)
        if not res.ok:
            self.text(Severity.WARNING, res.reason)
        result = ACCEPTED if res.ok else DENIED
        self._ack(reply, MAV.MAV_CMD_DO_SET_MODE, result, msg.get_srcSystem(), msg.get_srcComponent())

    @staticmethod
    def _ack(reply: Reply, command: int, result: int, src_system: int, src_component: int) -> None:
        reply(reply.mav.command_ack_encode(command, result, 0, 0, src_system, src_component))

    # -- dispatch --------------------------------------------------------------------------------------
    def handle(self, cmd: Command, reply: Reply) -> Result:
        fn = self.table.get(cmd.command)
        if fn is None:
            return UNSUPPORTED, ""
        try:
            return fn(cmd, reply)
        except Exception as exc:  # a handler bug must not take the vehicle down
            return FAILED, f"command {cmd.command} failed: {type(exc).__name__}"

    @staticmethod
    def _result(res: CommandResult) -> Result:
        if res.ok:
            return ACCEPTED, ""
        return (FAILED if res.failed else DENIED), res.reason

    def _above_home(self, alt_m: float, frame: int) -> tuple[float, str]:
        """A command's altitude above home (NaN and the reason when it cannot be used)."""
        rel, problem = alt_above_home(alt_m, frame, COMMAND_FRAMES, self.core.home_amsl_m)
        if problem is FrameProblem.UNSUPPORTED:
            return rel, f"frame {frame} not supported for altitude"
        return rel, FRAME_WORDS.get(problem, "")

    # -- handlers ------------------------------------------------------------------------------------
    def arm_disarm(self, c: Command, reply: Reply) -> Result:
        arm, force = c.p[0], c.p[1] == FORCE_MAGIC
        if arm == 1.0:
            return self._result(self.core.arm(force))
        if arm == 0.0:
            return self._result(self.core.disarm(force))
        return DENIED, "Arm: param1 must be 0 or 1"

    def takeoff(self, c: Command, reply: Reply) -> Result:
        alt = c.p[6]
        if not math.isfinite(alt):
            return self._result(self.core.takeoff(alt))  # nothing to convert: the core decides (NaN: its default)
        # PX4's NAV_TAKEOFF altitude is AMSL in COMMAND_LONG too (QGroundControl's PX4 plugin sends home + height).
        frame = MAV.MAV_FRAME_GLOBAL if self.px4 and c.frame is None else _command_frame(c.frame)
        rel, why = self._above_home(alt, frame)
        if why:
            return DENIED, "Takeoff: " + why
        return self._result(self.core.takeoff(rel))

    def land(self, c: Command, reply: Reply) -> Result:
        return self._result(self.core.land())

    def return_to_launch(self, c: Command, reply: Reply) -> Result:
        # MAV_CMD_NAV_RETURN_TO_LAUNCH (MAVSDK's return_to_launch): ArduCopter switches to RTL.
        return self._result(self.core.set_mode(Mode.RTL))

    def set_mode(self, c: Command, reply: Reply) -> Result:
        base, custom = c.p[0], c.p[1]
        if not (math.isfinite(base) and math.isfinite(custom)):
            return DENIED, "Mode: parameters must be finite"
        if self.px4:  # PX4's DO_SET_MODE: param2 the main mode, param3 the sub mode (commander.cpp)
            sub = c.p[2] if math.isfinite(c.p[2]) else 0.0
            custom = float(px4_custom_mode(int(custom) & 0xFF, int(sub) & 0xFF))
        problem = mode_problem(int(base), int(custom), self.modes)
        if problem is not ModeProblem.NONE:
            return DENIED, self.mode_words[problem].format(int(custom))
        return self._result(self.core.set_mode(int(custom)))

    def change_altitude(self, c: Command, reply: Reply) -> Result:
        frame = int(c.p[1]) if math.isfinite(c.p[1]) else -1
        rel, why = self._above_home(c.p[0], frame)
        if why:
            return DENIED, "Altitude: " + why
        return self._result(self.core.set_target_alt(rel))

    def reposition(self, c: Command, reply: Reply) -> Result:
        alt = c.p[6]
        if self.px4 and c.p[1] == REPOSITION_CHANGE_MODE and self.core.flying:
            # PX4 flies a reposition in Hold (commander: CHANGE_MODE); without an altitude it is QGroundControl's
            # Pause: stop and hold there (BRAKE, shown as Hold).
            res = self.core.set_mode(Mode.BRAKE if math.isnan(alt) else Mode.GUIDED)
            if not res.ok:
                return self._result(res)
        if math.isnan(alt):
            return ACCEPTED, ""  # altitude unchanged (common.xml: NaN); we have no horizontal axis
        frame = c.frame if c.frame is not None else MAV.MAV_FRAME_GLOBAL
        rel, why = self._above_home(alt, frame)
        if why:
            return DENIED, "Reposition: " + why
        return self._result(self.core.set_target_alt(rel))

    def mission_start(self, c: Command, reply: Reply) -> Result:
        # MAV_CMD_MISSION_START: param1 first item, param2 last item (0: from the current item / to the end).
        first, last = c.p[0], c.p[1]
        if not (math.isfinite(first) and math.isfinite(last)):
            return DENIED, "Mission start: items must be finite"
        if self.px4:  # PX4's plans have no home item: their item k is the core's k + 1 (0 0: the whole mission)
            first, last = (first + 1 if first or last else 0), (last + 1 if last else 0)
        return self._result(self.core.mission_start(int(first), int(last)))

    def set_mission_current(self, c: Command, reply: Reply) -> Result:
        # MAV_CMD_DO_SET_MISSION_CURRENT: param1 the item (-1: no change); param2 1 resets the mission (jump counters
        # and a completed state), not supported here.
        seq, reset = c.p[0], c.p[1]
        if not math.isfinite(seq) or seq < -1:
            return DENIED, "Mission current: item must be -1 or an item number"
        if reset == 1.0:
            return DENIED, "Mission current: reset (param2 1) not supported"
        if seq == -1:
            return ACCEPTED, ""
        return self._result(self.core.set_mission_current(int(seq) + self.px4))  # PX4: no home item

    def set_message_interval(self, c: Command, reply: Reply) -> Result:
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

    def get_message_interval(self, c: Command, reply: Reply) -> Result:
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

    def request_message(self, c: Command, reply: Reply) -> Result:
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

    def request_capabilities(self, c: Command, reply: Reply) -> Result:
        if c.p[0] != 1.0:
            return ACCEPTED, ""
        reply(self.downlink.build("AUTOPILOT_VERSION"))
        return ACCEPTED, ""

    def request_protocol_version(self, c: Command, reply: Reply) -> Result:
        reply.frame(self.downlink.protocol_version())
        return ACCEPTED, ""

    def get_home_position(self, c: Command, reply: Reply) -> Result:
        reply(self.downlink.build("HOME_POSITION"))
        return ACCEPTED, ""

    def calibration(self, c: Command, reply: Reply) -> Result:
        p = c.p
        if not all(math.isfinite(x) for x in p):
            return DENIED, "Calibration: parameters must be finite"
        if p[2] == 1.0 and all(x == 0.0 for i, x in enumerate(p) if i != 2):
            return self._result(self.core.rezero_baro())
        if all(x == 0.0 for x in p):
            return ACCEPTED, ""
        return UNSUPPORTED, "Calibration: only the barometer (param3 = 1)"

    def reboot(self, c: Command, reply: Reply) -> Result:
        what = c.p[0]
        if what == 0.0:
            return ACCEPTED, ""
        if what not in (1.0, 2.0):
            return UNSUPPORTED, "Reboot: param1 must be 1 (reboot) or 2 (shutdown)"
        if self.core.armed:
            return DENIED, "Reboot: disarm first"
        self.request_reboot(what == 2.0)
        return ACCEPTED, ""
