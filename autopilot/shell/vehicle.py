"""The autopilot process: the fixed-rate shell around the flight core.

Owns the links (sim, ground stations), the vehicle clock, the task table, telemetry, the parameter service
and the .tlog. Lockstep: one core step per sensor frame, on the frame's sim time. Realtime: a fixed-rate
loop that sleeps to an absolute deadline (and with ``--spin-us`` spins the last part of the way), runs on
the latest frame, and counts and skips missed ticks. Vehicle timers run on vehicle time; timers about peers
(GCS heartbeat, a silent sim) on wall time. The loop never raises: errors are reported by a rate-limited
STATUSTEXT.
"""

from __future__ import annotations

import functools
import json
import math
import selectors
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

from autopilot.core.flight import CoreInputs, CoreOutputs, FlightCore, Severity
from autopilot.params import ParamSet
from autopilot.wire.dialect import MAV, codec
from autopilot.wire.framing import WireSpec, frame_v2, protocol_version_frame
from autopilot.wire.signing import Signing
from autopilot.wire.spin import SpinWait

from .gcs import GcsService
from .links import Endpoint, Link, TcpServer, UdpLink
from .param_service import ParamService, ParamStore, load_into
from .scheduler import LoopStats, Scheduler, Task
from .simlink import SensorFrame, SimLink
from .telemetry import LOG_STREAMS, Builder, Streams
from .tlog import TlogWriter, new_log_path

SIM_HEARTBEAT_S = 0.5  # wall: how often to knock on the sim's door while no frames arrive
SIM_LOST_S = 1.0  # wall: a silent sim link is reported after this long
HOUSEKEEPING_S = 0.05  # wall: peer timers (GCS and sim link loss), param store, tlog flush
SPIN_MARGIN_S = 0.00002  # realtime with --spin-us: spin this much beyond the timer's median lateness
STATUSTEXT_REPEAT_S = 1.0  # wall: the same rate-limited text at most this often
LOG_RATE_HZ = 10.0  # controller/estimator internals in the tlog; truth and u are logged every tick
DT_CLAMP = (0.25, 4.0)  # dt limits as multiples of the nominal period
_SIM_STATE_ID, _SIM_STATE_EXTRA = MAV.MAVLINK_MSG_ID_SIM_STATE, MAV.MAVLink_sim_state_message.crc_extra


@dataclass
class VehicleConfig:
    instance: int = 0
    sysid: int = 1
    rate_hz: float = 100.0
    realtime: bool = False
    sim_host: str = "127.0.0.1"
    sim_port: int = 4560
    gcs: list[Endpoint] = field(default_factory=list)
    log_dir: Path | None = Path("logs")
    state_dir: Path | None = None
    run_for_s: float | None = None  # wall seconds, for benchmarks and tests
    script: list = field(default_factory=list)  # [(vehicle_time_s, Command)], see cli.parse_script
    signing_key: Path | None = None  # MAVLink 2 signing key file (GCS links)
    spin_us: int = 0  # lockstep: busy-wait this long for the next frame; realtime: at most this long before each
    # deadline (0 = never)


class Stats(LoopStats):
    def summary_load(self) -> int:
        if not self.work_us:
            return 0
        recent = self.work_us[-200:]
        return int(min(1000.0, sum(recent) / len(recent) / (self.period_s * 1e6) * 1000.0))


class Vehicle:
    def __init__(self, cfg: VehicleConfig) -> None:
        self.cfg = cfg
        self.sysid, self.compid = cfg.sysid, MAV.MAV_COMP_ID_AUTOPILOT1
        self.rate_hz = cfg.rate_hz
        self.period_s = 1.0 / cfg.rate_hz
        self.mav = codec(self.sysid, self.compid)
        # Frames only the .tlog gets (the internals at LOG_RATE_HZ) come from the log component with their own
        # sequence, so a ground station never sees a gap in the autopilot's sequence numbers.
        self.log_mav = codec(self.sysid, MAV.MAV_COMP_ID_LOG)
        self.log_streams = Streams({name: LOG_RATE_HZ for name in LOG_STREAMS})
        # Links whose rates were never changed share one table, so its due times are worked out once a tick;
        # a rate request gives the requesting link a copy of its own first (rates are per link).
        self.default_streams = Streams()
        self.signing = Signing(cfg.signing_key)
        self.signing.apply_outgoing(self.mav)
        self.params = ParamSet()
        self.store = ParamStore(Path(cfg.state_dir) / "params.json") if cfg.state_dir else None
        self._pending_texts: list[tuple[Severity, str]] = []
        if self.store:
            for w in load_into(self.params, self.store):
                self._pending_texts.append((Severity.WARNING, w))
        self.core = FlightCore(self.params)
        self.builder = Builder(self)
        self.gcs = GcsService(self)
        self.param_service = ParamService(
            self.params,
            self.mav,
            self.store,
            can_write=self._param_veto,
            on_text=lambda sev, text: self.statustext(Severity(sev), text),
        )
        # A timed run (--run-for) keeps every tick's statistics, so vtol-bench sees the whole run.
        self.stats = Stats(self.period_s, window=max(2000, int((cfg.run_for_s or 0.0) * cfg.rate_hz) + 100))
        self.sim = SimLink(cfg.sim_host, cfg.sim_port, self.sysid, period_us=int(round(1e6 / cfg.rate_hz)))
        self.links: list[Link] = []
        self.tcp_servers: list[TcpServer] = []
        # Lockstep waits for the sim and the peers (GCS links, TCP servers) in one epoll. Realtime sleeps in
        # select(2) on the peers only: its timeout has µs resolution (epoll's has ms), and the sim's frames,
        # which are read at each tick, do not wake the process between ticks.
        self.sel = selectors.SelectSelector() if cfg.realtime else selectors.DefaultSelector()
        if not cfg.realtime:
            self.sel.register(self.sim, selectors.EVENT_READ, self._on_sim_readable)
        for ep in cfg.gcs:
            self._open(ep)
        self.tlog = TlogWriter(new_log_path(cfg.log_dir, self.sysid)) if cfg.log_dir else None
        self.vehicle_time_s = 0.0
        self.last_out: CoreOutputs | None = None
        self.last_frame: SensorFrame | None = None
        self._frame_k = 0  # realtime: the tick that read the last frame
        self.requester_link: Link | None = None
        self._last_sim_us: int | None = None
        self._time_offset_s = 0.0
        self._last_frame_wall = None
        self._sim_lost_reported = False
        self._sim_hb_wall = 0.0
        self._housekeeping_wall = 0.0
        self._hb_wall = 0.0
        self._hb_vehicle_s = -1.0
        self._text_wall: dict[str, float] = {}
        self._next_log_s = 0.0
        self._reboot = None
        self._script = sorted(cfg.script, key=lambda tc: tc[0])
        self.running = True
        self.scheduler = Scheduler(
            [
                # task               rate Hz   budget µs  function
                Task("telemetry", cfg.rate_hz, 400.0, self._task_telemetry),
                Task("params", 50.0, 500.0, lambda t: self.param_service.poll()),
                Task("events", 50.0, 200.0, lambda t: self._flush_events()),
            ],
            on_error=lambda name, exc: self.statustext(
                Severity.ERROR, f"task {name}: {type(exc).__name__}: {exc}"[:50], rate_limited=True
            ),
        )

    # -- links ---------------------------------------------------------------------------------------
    def _open(self, ep: Endpoint) -> None:
        if ep.kind == "tcpin":
            srv = TcpServer(ep)
            self.tcp_servers.append(srv)
            self.sel.register(srv, selectors.EVENT_READ, lambda: self._accept(srv))
        else:
            link = UdpLink(ep)
            self._add_link(link)

    def _add_link(self, link: Link) -> None:
        self._prune_links()  # a closed link must leave the selector before its descriptor is reused
        self.signing.apply_incoming(link.parser)
        link.streams = self.default_streams  # until a request gives it its own (see own_streams)
        self.links.append(link)
        self.sel.register(link, selectors.EVENT_READ, lambda: self._on_gcs_readable(link))

    def _prune_links(self) -> None:
        """Forget links that closed (a TCP client that left, or one dropped while sending)."""
        for link in [lk for lk in self.links if lk.closed]:
            self.links.remove(link)
            try:
                self.sel.unregister(link)
            except (KeyError, ValueError):
                pass

    def _accept(self, srv: TcpServer) -> None:
        for link in srv.accept_all():
            self._add_link(link)

    def _on_gcs_readable(self, link: Link) -> None:
        for msg in link.read():
            if self.tlog and msg.get_type() != "SETUP_SIGNING":  # the key never reaches the log
                self.tlog.write(msg.get_msgbuf(), self.vehicle_time_s)
            try:
                self.gcs.handle(msg, link)
            except Exception as exc:  # never let one bad message stop the loop
                self.statustext(Severity.ERROR, f"GCS msg {msg.get_type()}: {type(exc).__name__}", rate_limited=True)
        if link.closed:
            self._prune_links()

    # -- sending -------------------------------------------------------------------------------------
    def _sent(self, buf: bytes) -> bytes:
        """Every frame we send, once framed with ``mav.seq``: count the sequence and log the frame."""
        self.mav.seq = (self.mav.seq + 1) % 256  # pymavlink's pack() leaves the sequence to send(); we count
        if self.tlog:
            self.tlog.write(buf, self.vehicle_time_s)
        return buf

    def _pack(self, msg) -> bytes:
        return self._sent(msg.pack(self.mav))

    def _write_all(self, buf: bytes) -> None:
        for link in self.links:
            link.write(buf)

    def _encode(self, name: str, mav) -> bytes | None:
        """Telemetry message ``name`` framed with ``mav``'s identity and sequence number (neither counted nor
        logged here), without a pymavlink object when it can be: unsigned and no array fields, byte for byte
        what pymavlink packs. SIM_STATE is the sim's frame re-addressed. None for a name we do not build."""
        if name == "SIM_STATE":
            raw = self.builder.sim_state_raw()
            if raw is None:
                return None
            frame = raw.get_msgbuf()
            if mav.signing.sign_outgoing or frame[0] != 0xFD or frame[2] != 0:
                return raw.pack(mav)  # signing on, or a MAVLink 1 / signed frame from the sim
            # The sim's unsigned MAVLink 2 frame re-addressed: its payload as received (wire order, trimmed).
            return frame_v2(
                mav.seq, mav.srcSystem, mav.srcComponent, _SIM_STATE_ID, _SIM_STATE_EXTRA, bytes(frame[10:-2])
            )
        entry = self.builder.fields(name)
        if entry is None:
            return None
        cls, fields = entry
        spec = WireSpec.of(cls)
        if spec is None or mav.signing.sign_outgoing:
            return cls(*fields).pack(mav)
        return spec.frame(mav.seq, mav.srcSystem, mav.srcComponent, fields)

    def _frame(self, name: str) -> bytes | None:
        """Telemetry message ``name`` framed for every link, counted and logged like every frame we send."""
        buf = self._encode(name, self.mav)
        return self._sent(buf) if buf is not None else None

    def broadcast(self, msg) -> None:
        self._write_all(self._pack(msg))

    def send_on(self, link: Link, msg) -> None:
        link.write(self._pack(msg))

    def send_to_requester(self, msg) -> None:
        if self.requester_link is not None:
            self.send_on(self.requester_link, msg)
        else:
            self.broadcast(msg)

    def send_protocol_version(self) -> None:
        """PROTOCOL_VERSION (id 300, missing from pymavlink's generated dialects, framed by autopilot.wire),
        signed like every other frame when signing is on."""
        buf = protocol_version_frame(self.mav.seq, self.sysid, self.compid, self.mav.signing)
        self._sent(buf)
        targets = [self.requester_link] if self.requester_link is not None else self.links
        for link in targets:
            link.write(buf)

    def statustext(self, severity: Severity, text: str, rate_limited: bool = False) -> None:
        if rate_limited:
            now = time.monotonic()
            if now - self._text_wall.get(text, -1e9) < STATUSTEXT_REPEAT_S:
                return
            self._text_wall[text] = now
            if len(self._text_wall) > 256:
                self._text_wall.clear()
        data = text.encode("utf-8", "replace")
        if len(data) <= 50:
            self.broadcast(self.mav.statustext_encode(int(severity), data))
            return
        # Longer texts go out in 50-byte chunks sharing an id (MAVLink STATUSTEXT chunking).
        self._text_id = (getattr(self, "_text_id", 0) % 65535) + 1
        for i in range(0, len(data), 50):
            self.broadcast(self.mav.statustext_encode(int(severity), data[i : i + 50], self._text_id, i // 50))

    def _flush_events(self) -> None:
        for sev, text in self._pending_texts:
            self.statustext(sev, text)
        self._pending_texts.clear()
        for sev, text in self.core.drain_events():
            self.statustext(sev, text)

    # -- vehicle state for telemetry --------------------------------------------------------------------
    def system_status(self) -> int:
        if self.core.failsafes:
            return MAV.MAV_STATE_CRITICAL
        if not self.core.baro.done:
            return MAV.MAV_STATE_BOOT
        return MAV.MAV_STATE_ACTIVE if self.core.armed else MAV.MAV_STATE_STANDBY

    def msg_name(self, mid: int) -> str | None:
        cls = MAV.mavlink_map.get(mid)
        return cls.msgname if cls is not None else None

    def _param_veto(self, name: str, value: float) -> tuple[bool, str]:
        if self.core.armed and name.startswith("VEH_"):
            return False, f"{name} can only change while disarmed"
        return True, ""

    def setup_signing(self, key: bytes) -> tuple[bool, str]:
        """SETUP_SIGNING: refused while armed; applies the key to every link at once."""
        if self.core.armed:
            return False, "Signing: disarm first"
        self.signing.set_key(key)
        self.signing.apply_outgoing(self.mav)
        for link in self.links:
            self.signing.apply_incoming(link.parser)
        return True, "Signing " + ("enabled" if self.signing.enabled else "disabled")

    def params_service_handle(self, msg, link: Link) -> None:
        self.param_service.handle(msg, lambda m: self.send_on(link, m), self.broadcast)

    def request_reboot(self, shutdown: bool) -> None:
        self._reboot = "shutdown" if shutdown else "reboot"

    # -- the tick ------------------------------------------------------------------------------------
    def _on_sim_readable(self) -> None:
        """Lockstep: the sim's next frame (one per wake-up; the next select finds any other)."""
        frames = self.sim.read_frames(1)
        if frames:
            self._sim_heard()
            for f in frames:
                self._lockstep_frame(f)

    def _read_sim_latest(self, k: int) -> bool:
        """Realtime, at tick ``k``: the newest sensor frame into ``last_frame``; True if a new one came.

        The sim sends one per period, so the frame waiting is normally the newest and one recv() does. Reading on
        until the socket is empty costs a failing recv() on a cold cache, so it is done only while the frame read is
        older than this tick expects (by half a period or more): after skipped ticks, when the two clocks' phases
        cross, after a sim restart."""
        sim = self.sim
        frames = sim.read_frames(1)
        if not frames:
            return False
        if self._last_sim_us is not None:
            expect_us = self._last_sim_us + (k - self._frame_k) * sim.period_us - sim.period_us // 2
            while frames[-1].time_us < expect_us:
                more = sim.read_frames(1)
                if not more:
                    break
                frames += more
        self._frame_k = k
        self._sim_heard()
        for f in frames:
            self._accept_frame_time(f)
        self.last_frame = frames[-1]
        return True

    def _sim_heard(self) -> None:
        self._last_frame_wall = time.monotonic()
        if self._sim_lost_reported:
            self._sim_lost_reported = False
            self.statustext(Severity.NOTICE, "Sim link restored")

    def _accept_frame_time(self, f: SensorFrame) -> bool:
        """Duplicate / restart detection on the sim's clock. Returns False for a duplicate."""
        last = self._last_sim_us
        if last is not None:
            if f.time_us == last:
                return False
            if f.time_us < last:
                # Sim restarted: reset the estimator and our reference time; keep the vehicle clock monotonic.
                if not self.cfg.realtime:
                    self._time_offset_s = self.vehicle_time_s + self.period_s - f.time_us / 1e6
                self.core.reset_estimator("Sim restarted: estimator reset")
                self._last_sim_us = None
        self._last_sim_us = f.time_us
        return True

    def _lockstep_frame(self, f: SensorFrame) -> None:
        t0 = time.perf_counter()
        prev_us = self._last_sim_us
        if not self._accept_frame_time(f):
            self.sim.resend_last()  # the sim lost our reply: answer again, do not step twice
            return
        if prev_us is None or f.time_us < prev_us:
            dt = self.period_s
        else:
            dt = self._clamp_dt((f.time_us - prev_us) / 1e6)
        self.last_frame = f
        self._step(self._time_offset_s + f.time_us / 1e6, f, dt, True)
        self.stats.add(0.0, (time.perf_counter() - t0) * 1e6)

    def _clamp_dt(self, dt: float) -> float:
        lo, hi = DT_CLAMP[0] * self.period_s, DT_CLAMP[1] * self.period_s
        if dt < lo or dt > hi:
            self.stats.dt_clamps += 1
            return min(max(dt, lo), hi)
        return dt

    def _run_script(self, vehicle_time_s: float) -> None:
        """Scripted commands (``--script``) run at their vehicle time through the normal command handler."""
        while self._script and self._script[0][0] <= vehicle_time_s + 1e-9:
            _t, cmd = self._script.pop(0)
            result, reason = self.gcs.commands.handle(cmd)
            self.statustext(
                Severity.INFO if result == MAV.MAV_RESULT_ACCEPTED else Severity.WARNING,
                f"script cmd {cmd.command}: result {result}" + (f" ({reason})" if reason else ""),
            )

    def _step(self, vehicle_time_s: float, f: SensorFrame | None, dt: float, fresh: bool) -> None:
        self.vehicle_time_s = vehicle_time_s
        if self._script:
            self._run_script(vehicle_time_s)
        press = f.press_hpa if (f is not None and fresh) else math.nan
        temp = f.temp_c if f is not None else math.nan
        try:
            out = self.core.step(CoreInputs(vehicle_time_s, press, temp), dt)
            self.last_out = out
            u = out.u
        except Exception as exc:  # never raise in the loop: hold the last command and say so
            u = self.core.u if math.isfinite(self.core.u) else 0.0
            self.statustext(Severity.CRITICAL, f"core step failed: {type(exc).__name__}", rate_limited=True)
        if f is not None:
            buf = self.sim.send_actuator(f.time_us, u, not self.cfg.realtime)
            if self.tlog:
                if fresh:
                    self.tlog.write_many([m.get_msgbuf() for m in f.raw] + [buf], vehicle_time_s)
                else:
                    self.tlog.write(buf, vehicle_time_s)
        self.scheduler.run_due(vehicle_time_s)

    def own_streams(self, link: Link) -> Streams:
        """The link's own rate table, split off the shared default one before its first change."""
        if link.streams is self.default_streams:
            link.streams = self.default_streams.copy()
        return link.streams

    def requested_streams(self) -> list[Streams]:
        """The rate tables a rate request applies to: the requesting link's, or every link's for a scripted one."""
        if self.requester_link is not None:
            return [self.own_streams(self.requester_link)]
        tables = {id(link.streams): link.streams for link in self.links} or {0: self.default_streams}
        return list(tables.values())

    def _task_telemetry(self, t_s: float) -> None:
        if t_s - self._hb_vehicle_s >= 1.0:
            self._send_heartbeat()
        frames: dict[str, bytes | None] = {}  # each message built and packed once per tick, for every link due
        shared_due = None
        for link in self.links:
            if link.streams is self.default_streams:
                if shared_due is None:
                    shared_due = self.default_streams.due(t_s)
                due = shared_due
            else:
                due = link.streams.due(t_s)
            if not due:  # most ticks
                continue
            for name in due:
                if name not in frames:
                    frames[name] = self._frame(name)
                buf = frames[name]
                if buf is not None:
                    link.write(buf)
        if self.tlog:
            for name in self.log_streams.due(t_s):
                if name not in frames:  # a link sent it this tick: already in the log
                    self.tlog.write(self._encode(name, self.log_mav), self.vehicle_time_s)
                    self.log_mav.seq = (self.log_mav.seq + 1) % 256

    def _send_heartbeat(self) -> None:
        self._hb_vehicle_s = self.vehicle_time_s
        self._hb_wall = time.monotonic()
        self._write_all(self._frame("HEARTBEAT"))

    # -- housekeeping on wall time -------------------------------------------------------------------
    def _housekeeping(self, now: float) -> None:
        if now - self._housekeeping_wall < HOUSEKEEPING_S:
            return
        self._housekeeping_wall = now
        if self._last_frame_wall is None or now - self._last_frame_wall > SIM_HEARTBEAT_S:
            if now - self._sim_hb_wall >= SIM_HEARTBEAT_S:
                self._sim_hb_wall = now
                self.sim.send_heartbeat()
        if (
            self._last_frame_wall is not None
            and not self._sim_lost_reported
            and now - self._last_frame_wall > SIM_LOST_S
        ):
            self._sim_lost_reported = True
            self.statustext(Severity.CRITICAL, "Sim link lost: no sensor frames")
        if now - self._hb_wall >= 1.0:
            self._send_heartbeat()
        self._check_gcs(now)
        self._prune_links()
        if self.signing.enabled:
            self.signing.apply_outgoing(self.mav)  # keep the signing timestamp on the wall clock
        self.param_service.poll()
        self._flush_events()
        if self.tlog:
            self.tlog.maybe_flush(now)

    def _check_gcs(self, now: float) -> None:
        """GCS heartbeat-loss failsafe, on wall time, armed only once a GCS has been heard (FS_GCS_*)."""
        last = self.gcs.last_gcs_heartbeat_wall
        if last is None:
            return
        lost = now - last > self.params["FS_GCS_TIMEOUT"]
        action = int(self.params["FS_GCS_ENABLE"])
        if lost and action and "gcs" not in self.core.failsafes:
            self.core.gcs_lost(action)
            self._send_heartbeat()
        elif not lost and "gcs" in self.core.failsafes:
            self.core.gcs_regained()

    # -- main loops ----------------------------------------------------------------------------------
    def stop(self, *_args) -> None:
        self.running = False

    def run(self) -> int:
        signal.signal(signal.SIGTERM, self.stop)
        signal.signal(signal.SIGINT, self.stop)
        end = None if self.cfg.run_for_s is None else time.monotonic() + self.cfg.run_for_s
        try:
            if self.cfg.realtime:
                self._run_realtime(end)
            else:
                self._run_lockstep(end)
        finally:
            self.close()
            # The loop statistics at exit, one JSON line (read by vtol-bench) and the task table.
            print("vtol-autopilot: loop stats " + json.dumps(self.stats.summary()), flush=True)
            print(self.scheduler.table(), flush=True)
        return 0

    def _serve_peers(self, timeout_s: float) -> bool:
        """Realtime: wait up to ``timeout_s`` for a peer and serve what arrived; False when none did."""
        try:
            ready = self.sel.select(timeout_s)
        except (OSError, ValueError):  # a link closed since it was last pruned: select(2) refuses its fd
            self._prune_links()
            return True
        for key, _ in ready:
            key.data()
        return bool(ready)

    def _run_lockstep(self, end: float | None) -> None:
        # --spin-us: busy-wait for the next frame (or any GCS datagram). A sim running flat out on another core
        # answers in tens of µs, and waking a sleeping vCPU costs about as much; a paced sim makes the spins time
        # out, and then they back off.
        spin = SpinWait(self.cfg.spin_us * 1e-6, time.perf_counter)
        select = self.sel.select
        poll_now = functools.partial(select, 0)
        while self.running and self._reboot is None:
            for key, _ in spin.wait(poll_now) or select(0.02):
                key.data()
            now = time.monotonic()
            self._housekeeping(now)
            if end is not None and now >= end:
                break

    def _run_realtime(self, end: float | None) -> None:
        t0 = time.monotonic()
        k = 0
        last_k = -1
        # One wake-up per tick: sleep to the deadline in select() on the peers, so the sim's frames wait in their
        # socket until the tick instead of waking the process for each (on a VM every wake-up costs ~0.1 ms of
        # CPU); a GCS datagram or connection is served when it arrives. The tick then reads the sim socket
        # directly, which saves a poll per tick. The timer wakes ~0.1-0.15 ms late here; --spin-us trades CPU
        # for that: sleep to the timer's median lateness (of the last 64 wake-ups, plus a margin, at most
        # --spin-us) before the deadline and spin the rest. By default (0) the loop only sleeps.
        spin_max = self.cfg.spin_us * 1e-6
        spin_s, wakes = spin_max, []
        while self.running and self._reboot is None:
            deadline = t0 + k * self.period_s
            target = deadline - spin_s
            while (wait := target - time.monotonic()) > 0.0:
                if self._serve_peers(wait):
                    continue  # served a peer before the deadline: sleep again for the rest
                if spin_max:
                    wakes.append(time.monotonic() - target)
                    if len(wakes) == 64:
                        wakes.sort()
                        spin_s = min(max(wakes[32] + SPIN_MARGIN_S, SPIN_MARGIN_S), spin_max)
                        wakes.clear()
                break
            while time.monotonic() < deadline:
                pass
            start = time.monotonic()
            fresh = self._read_sim_latest(k)
            self._housekeeping(start)
            # After skipped ticks the step covers all of the time since the last one (clamped, and counted).
            dt = self.period_s if last_k < 0 else self._clamp_dt((k - last_k) * self.period_s)
            last_k = k
            self._step(self._time_offset_s + k * self.period_s, self.last_frame, dt, fresh)
            done = time.monotonic()
            self.stats.add((start - deadline) * 1e6, (done - start) * 1e6)
            k += 1
            behind = done - (t0 + k * self.period_s)
            if behind > 0.0:
                missed = int(behind // self.period_s) + 1
                self.stats.missed += missed
                k += missed  # skip, never catch up in a burst
            if end is not None and done >= end:
                break

    def close(self) -> None:
        if self.store:
            self.store.close()
        if self.tlog:
            self.tlog.close()
        for link in self.links:
            link.close()
        for srv in self.tcp_servers:
            srv.close()
        self.sim.close()
