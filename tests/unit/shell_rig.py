"""The shell's services from :func:`~autopilot.shell.services.build_services` (the vehicle's one wiring), over
in-memory links: no sockets, no processes.

A real flight core flies a real plant and barometer (``sim_bridge.batch.closed_loop.ClosedLoop``, seeded); every
service around it is the real one, and every frame they send lands in a :class:`FakeLink`'s list, to be parsed back
as a ground station would.
"""

from __future__ import annotations

import math

from autopilot.core.flight import FlightCore, FlightState
from autopilot.core.params import ParamSet
from autopilot.shell.commands import Command
from autopilot.shell.identity import DEFAULT_IDENTITY, Identity
from autopilot.shell.scheduler import LoopStats
from autopilot.shell.services import Context, Hooks, Storage, build_services
from autopilot.shell.telemetry import Builder, Snapshot
from autopilot.wire.dialect import MAV, codec
from sim_bridge.batch.closed_loop import ClosedLoop, CoreView
from sim_bridge.plant.baro import BaroConfig

SYSID, COMPID = 1, MAV.MAV_COMP_ID_AUTOPILOT1
GCS_SYS, GCS_COMP = 255, 190
FIELD_AMSL_M = 488.0  # home well above sea level, so a frame mix-up shows
RATE_HZ = 100.0
ACCEPTED, DENIED, UNSUPPORTED, FAILED = (
    MAV.MAV_RESULT_ACCEPTED,
    MAV.MAV_RESULT_DENIED,
    MAV.MAV_RESULT_UNSUPPORTED,
    MAV.MAV_RESULT_FAILED,
)


class FakeLink:
    """A ground-station link that keeps what is written to it."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.parser = codec(0)
        self.streams = None
        self.seq = 0  # numbered by the outbox, as a real link is
        self.can_send = True
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        """One write may hold several frames (a tick's telemetry in one datagram): kept one frame per entry."""
        buf = bytes(buf)
        while buf:
            if buf[0] == 0xFD:  # MAVLink 2: 10-byte header, payload, CRC, and a 13-byte signature when flagged
                n = 12 + buf[1] + (13 if buf[2] & 1 else 0)
            else:  # MAVLink 1
                n = 8 + buf[1]
            self.frames.append(buf[:n])
            buf = buf[n:]

    def take(self) -> list:
        """Everything written since the last take, parsed (a frame pymavlink has no definition for comes back
        as UNKNOWN_<id>)."""
        msgs = []
        for buf in self.frames:
            msgs.extend(self.parser.parse_buffer(buf) or [])
        self.frames.clear()
        assert all(m.get_type() != "BAD_DATA" for m in msgs), msgs
        return msgs


def of_type(msgs: list, kind: str) -> list:
    return [m for m in msgs if m.get_type() == kind]


def statustexts(msgs: list) -> list[tuple[int, str]]:
    """(severity, text) of each STATUSTEXT, chunks of one id joined (MAVLink STATUSTEXT chunking)."""
    out: list[tuple[int, str]] = []
    open_ids: dict[int, int] = {}  # chunked text id -> its index in out
    for m in of_type(msgs, "STATUSTEXT"):
        if m.id and m.id in open_ids:
            sev, text = out[open_ids[m.id]]
            out[open_ids[m.id]] = (sev, text + m.text)
            continue
        if m.id:
            open_ids[m.id] = len(out)
        out.append((m.severity, m.text))
    return out


def texts(msgs: list) -> list[str]:
    return [text for _, text in statustexts(msgs)]


class Rig:
    """The services around one flight core as :func:`~autopilot.shell.services.build_services` wires them for the
    vehicle, two links ``a`` and ``b``, a fake wall clock ``wall_s``; the process's hooks are recorded. ``spied``:
    the services (and ``core``) get a :class:`~sim_bridge.batch.closed_loop.CoreView` of the loop's core."""

    def __init__(self, params: ParamSet | None = None, seed: int = 3, storage: Storage | None = None,
                 identity: Identity = DEFAULT_IDENTITY, spied: bool = False) -> None:  # fmt: skip
        self.params = params or ParamSet()
        self.loop = ClosedLoop(self.params, baro=BaroConfig(field_amsl_m=FIELD_AMSL_M), seed=seed, rate_hz=RATE_HZ)
        if identity is not DEFAULT_IDENTITY:  # the core with the identity's mode table, as vehicle.py builds it
            self.loop.core = FlightCore(self.params, identity.modes)
        # spied: the services are handed a CoreView, on which a test may replace the core's methods
        self.core = core = CoreView(self.loop.core) if spied else self.loop.core
        self.wall_s = 0.0
        self.mav = codec(SYSID, COMPID)
        self.a, self.b = FakeLink("a"), FakeLink("b")
        self.links = [self.a, self.b]
        self.stats = LoopStats(1.0 / RATE_HZ)
        self.reboots: list[bool] = []
        self.keys: list[bytes] = []
        self.signing_answer = (True, "Signing: key set")
        self.gcs_lost_calls = 0
        self.failures: list[tuple[int, int]] = []  # MAV_CMD_INJECT_FAILURE's (unit, type) forwarded to the sim
        ctx = Context(SYSID, COMPID, RATE_HZ, lambda: core.time_s, lambda: self.wall_s)
        hooks = Hooks(
            self.reboots.append, self._set_key, self._on_gcs_lost, lambda *failure: self.failures.append(failure)
        )
        builder = Builder(SYSID, identity, unix_time=lambda: 1.7e9, fence=core.fence.sys_status)
        self.services = s = build_services(
            core, self.params, ctx, self.mav, self.links, builder, self.snapshot, hooks, storage or Storage()
        )
        self.streams, self.outbox, self.downlink = s.streams, s.outbox, s.downlink
        self.commands, self.param_service, self.missions, self.ftp = s.commands, s.param_service, s.missions, s.ftp
        self.inbound, self.presence = s.inbound, s.presence
        self.gcs_mav = codec(GCS_SYS, GCS_COMP)
        self.downlink_k = 0  # the downlink's own tick count (see streamed)

    def _set_key(self, key: bytes) -> tuple[bool, str]:
        self.keys.append(key)
        return self.signing_answer

    def _on_gcs_lost(self) -> None:
        self.gcs_lost_calls += 1

    def snapshot(self) -> Snapshot:
        return Snapshot(self.core.time_s, self.core.outputs(), None, self.stats)

    # -- driving the core ----------------------------------------------------------------------------
    def run_for(self, vehicle_s: float) -> None:
        self.loop.run_for(vehicle_s)

    def ready(self) -> Rig:
        """On the ground, baro zeroed and estimator converged: the pre-arm checks pass."""
        assert self.loop.run_until(lambda o: not o.status.prearm_failures, 5.0), self.core.prearm_failures()
        return self

    def armed(self) -> Rig:
        self.ready()
        assert self.core.arm().ok
        return self

    def flying(self, alt_m: float = 3.0) -> Rig:
        """In the air (IN_AIR) at ``alt_m`` in GUIDED, events drained."""
        self.armed()
        assert self.core.takeoff(alt_m).ok
        assert self.loop.run_until(lambda o: o.state == FlightState.IN_AIR, 20.0)
        self.core.drain_events()
        return self

    def streamed(self, seconds: float, name: str) -> tuple[int, ...]:
        """How many ``name`` frames each link gets from the downlink over the next ``seconds`` of its ticks."""
        for link in self.links:
            link.take()
        for _ in range(int(round(seconds * RATE_HZ))):
            self.downlink.run(self.downlink_k / RATE_HZ)
            self.downlink_k += 1
        return tuple(len(of_type(link.take(), name)) for link in self.links)

    # -- talking to the services ---------------------------------------------------------------------
    def command(self, command: int, *p: float, frame: int | None = None, link: FakeLink | None = None):
        """CommandHandler.handle of one command from the GCS, answered on ``link`` (None: scripted)."""
        params = tuple(float(x) for x in p) + (0.0,) * (7 - len(p))
        if frame is not None:  # COMMAND_INT: x, y are integers (degE7)
            params = params[:4] + (float(int(params[4])), float(int(params[5])), params[6])
        cmd = Command(command, params, frame, GCS_SYS, GCS_COMP)
        return self.commands.handle(cmd, self.outbox.reply_to(link))

    def send(self, msg, link: FakeLink | None = None, mav=None) -> list:
        """One message as the GCS (or ``mav``) packs it, parsed and handed to the inbound router as received on
        ``link`` (default ``a``); returns what ``link`` got, parsed (``b``'s frames stay in ``b``)."""
        link = link or self.a
        link.take()
        mav = mav or self.gcs_mav
        parsed = codec(0).parse_buffer(msg.pack(mav))
        assert parsed and len(parsed) == 1
        self.inbound.receive(parsed[0], link)
        return link.take()

    def command_long(self, command: int, *p: float, target=(SYSID, COMPID), link=None) -> list:
        p = tuple(float(x) for x in p) + (0.0,) * (7 - len(p))
        return self.send(self.gcs_mav.command_long_encode(*target, command, 0, *p), link)

    def command_int(self, command: int, frame: int, *p: float, x=0, y=0, z=math.nan, link=None) -> list:
        p = tuple(float(v) for v in p) + (0.0,) * (4 - len(p))
        return self.send(self.gcs_mav.command_int_encode(SYSID, COMPID, frame, command, 0, 0, *p, x, y, z), link)
