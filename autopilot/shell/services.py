"""The shell's services wired in one place, without sockets: :func:`build_services`.

:class:`~.vehicle.Vehicle` calls it with its real links list, codec, .tlog and stores, and adds the sockets, the
scheduler and the loops; the unit tests call it with in-memory links. What the services ask of the process around
them (a reboot, a signing key for every link, the failsafe's heartbeat, a fault for the sim) is a :class:`Hooks`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from autopilot.core.flight import FlightCore
from autopilot.core.params import ParamSet
from autopilot.wire.dialect import MAV, codec

from .commands import CommandHandler
from .downlink import Downlink
from .failure_service import FailureInjector
from .ftp import FtpService
from .ftp_logs import FtpLogs
from .gcs import LinkRequests
from .identity import Identity
from .inbound import Inbound
from .links import Link
from .log_service import LogService
from .mission_service import MESSAGES as MISSION_MESSAGES
from .mission_service import MissionService
from .mission_store import MissionStore
from .offboard import OffboardStream
from .onboard_log import OnboardLog
from .outbox import Outbox
from .param_names import ParamNames
from .param_service import ParamService, ParamStore
from .presence import GcsPresence
from .sticks import PilotSticks
from .streams import StreamTables
from .targets import GuidedTargets
from .telemetry import Builder, Snapshot
from .texts import Events, Texts


@dataclass(frozen=True)
class Context:
    """What every part of the shell shares: our identity, the control rate and the two clocks."""

    sysid: int
    compid: int
    rate_hz: float
    vehicle_time: Callable[[], float]  # sim time of the current step
    wall_time: Callable[[], float]  # monotonic host time: timers about external peers


@dataclass(frozen=True)
class Hooks:
    """What the services ask of the process around them."""

    request_reboot: Callable[[bool], None]  # shutdown: True
    set_signing_key: Callable[[bytes], tuple[bool, str]]  # for every link at once -> (ok, text)
    on_gcs_lost: Callable[[], None]  # the GCS failsafe started: report it at once
    forward_failure: Callable[[int, int], None]  # MAV_CMD_INJECT_FAILURE's (unit, type), to the sim
    timesync: Callable[[Any, Any], None] = lambda _msg, _link: None  # a TIMESYNC heard (request or answer), its link


@dataclass(frozen=True)
class Storage:
    """Where the services keep what outlives the process (None: nothing kept, as in the unit tests)."""

    params: ParamStore | None = None
    missions: MissionStore | None = None
    tlog: Any = None  # .tlog.TlogWriter
    logs: Any = None  # .onboard_log.LogFolder: the .bin logs


@dataclass(frozen=True)
class Services:
    outbox: Outbox
    streams: StreamTables
    downlink: Downlink
    texts: Texts
    events: Events
    param_service: ParamService
    missions: MissionService
    commands: CommandHandler
    presence: GcsPresence
    ftp: FtpService
    inbound: Inbound
    sticks: PilotSticks
    onboard_log: OnboardLog
    logs: LogService
    offboard: OffboardStream | None = None  # PX4's offboard stream (its loss timer is a wall task), else None


def param_veto(core: FlightCore) -> Callable[[str, float], tuple[bool, str]]:
    """PARAM_SET's check: the vehicle's model (VEH_*) changes only while disarmed."""

    def can_write(name: str, value: float) -> tuple[bool, str]:
        if core.armed and name.startswith("VEH_"):
            return False, f"{name} can only change while disarmed"
        return True, ""

    return can_write


def px4_offboard(core: FlightCore, params: ParamSet, ctx: Context, identity: Identity,
                 text: Callable[..., None]) -> OffboardStream | None:  # fmt: skip
    """PX4's setpoints are Offboard's stream, not GUIDED's targets: its service under that identity, else None."""
    return OffboardStream(core, params, ctx.wall_time, text) if identity is Identity.PX4 else None


def build_services(
    core: FlightCore,
    param_table: ParamSet,
    ctx: Context,
    mav: Any,
    links: list[Link],
    builder: Builder,
    snapshot: Callable[[], Snapshot],
    hooks: Hooks,
    storage: Storage = Storage(),
) -> Services:
    """Every service around ``core``, answering on ``links`` (the live list; a link added later is served) with
    ``mav`` (our codec: identity, sequence, signing). ``snapshot`` gives the vehicle as it is now (telemetry)."""
    streams = StreamTables(links)
    for link in links:
        streams.attach(link)
    outbox = Outbox(mav, links, storage.tlog, ctx.vehicle_time, ctx.wall_time)
    # Frames only the .tlog gets (the internals at the log rate) come from the log component with their own
    # sequence, so a ground station never sees a gap in the autopilot's sequence numbers.
    log_mav = codec(ctx.sysid, MAV.MAV_COMP_ID_LOG)
    downlink = Downlink(builder, outbox, streams, links, log_mav, snapshot)
    onboard_log = OnboardLog(storage.logs, param_table, snapshot, builder.imu_monitor)
    texts = Texts(outbox, onboard_log.message)
    param_service = ParamService(param_table, mav, storage.params, can_write=param_veto(core), on_text=texts.say,
                                 names=ParamNames(builder.identity), broadcast=outbox.broadcast)  # fmt: skip
    missions = MissionService(core, param_table, storage.missions, wall_time=ctx.wall_time, on_text=texts.say,
                              broadcast=outbox.broadcast, send_current=lambda: downlink.send_to_all("MISSION_CURRENT"),
                              home_item=builder.identity is not Identity.PX4)  # fmt: skip  # PX4's: no home item
    injector = FailureInjector(param_table, hooks.forward_failure, texts.say)  # gated by SIM_FAIL_EN
    commands = CommandHandler(core, streams, downlink, ctx.rate_hz, hooks.request_reboot, texts.say,
                              {MAV.MAV_CMD_INJECT_FAILURE: injector.inject}, builder.identity)  # fmt: skip
    presence = GcsPresence(core, param_table, ctx.wall_time, hooks.on_gcs_lost)
    ftp = FtpService(param_table, wall_time=ctx.wall_time, logs=FtpLogs(storage.logs) if storage.logs else None)
    logs = LogService(storage.logs, onboard_log, lambda: core.armed, texts.say)
    # The radio failsafe is reported at once as the GCS failsafe is (a HEARTBEAT showing CRITICAL).
    sticks = PilotSticks(core, param_table, ctx.sysid, ctx.vehicle_time, ctx.wall_time, hooks.on_gcs_lost)
    offboard = px4_offboard(core, param_table, ctx, builder.identity, texts.say)
    handlers = (
        commands.handlers()
        | presence.handlers()
        | GuidedTargets(core, texts.say).handlers()
        | ({"SET_POSITION_TARGET_LOCAL_NED": offboard.on_target_local} if offboard else {})
        | sticks.handlers()
        | LinkRequests(core, streams, ctx.vehicle_time, texts.say, hooks.set_signing_key, hooks.timesync).handlers()
        | {"FILE_TRANSFER_PROTOCOL": ftp.handle}
        | logs.handlers()
        | dict.fromkeys(MISSION_MESSAGES, missions.handle)
    )
    inbound = Inbound((ctx.sysid, ctx.compid), handlers, param_service.handle, outbox, storage.tlog, ctx.vehicle_time)
    events = Events(core, texts, downlink)
    return Services(
        outbox, streams, downlink, texts, events, param_service, missions, commands, presence, ftp, inbound,
        sticks, onboard_log, logs, offboard,
    )  # fmt: skip
