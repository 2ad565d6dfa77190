"""The autopilot process's composition root: builds the parts of the shell, wires them, and runs the loop.

What each part owns: :mod:`.peers` the ground-station links, :mod:`.outbox` every frame sent to them,
:mod:`.simlink` and :mod:`.simclock` the sim link and the vehicle clock, :mod:`.tick` one core step per frame,
:mod:`.scheduler` every periodic job on the vehicle and the wall clock, :mod:`.downlink` / :mod:`.telemetry` /
:mod:`.streams` the telemetry, :mod:`.gcs` / :mod:`.commands` / :mod:`.param_service` / :mod:`.mission_service` the
services, :mod:`.loops` the lockstep and realtime loops, :mod:`.tlog` the log. Nothing imports this module but the
CLI (and tests).
"""

from __future__ import annotations

import json
import selectors
import signal
from pathlib import Path
from typing import Any

from autopilot.core.flight import FlightCore, Severity
from autopilot.core.params import ParamSet
from autopilot.wire.dialect import MAV, codec
from autopilot.wire.signing import Signing

from .clock import SYSTEM_CLOCK, Clock
from .commands import CommandHandler, ScriptRunner
from .config import VehicleConfig
from .dispatch import EpollDispatcher
from .downlink import Downlink
from .failure_service import FailureInjector
from .ftp import FtpService
from .gcs import GcsService
from .identity import capabilities
from .links import Link
from .loops import run_lockstep, run_realtime
from .mission_service import MissionService
from .mission_store import MissionStore
from .outbox import Outbox
from .param_service import ParamService, ParamStore, load_into
from .peers import Peers
from .scheduler import EITHER, WALL, LoopStats, Scheduler, Task
from .simclock import SimClock
from .simlink import SimLink
from .streams import HEARTBEAT_HZ
from .telemetry import Builder, Snapshot
from .tick import SimWatch, Tick
from .tlog import TlogWriter, new_log_path


class Vehicle:
    def __init__(self, cfg: VehicleConfig, clock: Clock = SYSTEM_CLOCK) -> None:
        self.cfg, self.clock = cfg, clock
        self.sysid, self.compid = cfg.sysid, MAV.MAV_COMP_ID_AUTOPILOT1
        period_s = 1.0 / cfg.rate_hz
        # A timed run (--run-for) keeps every tick's statistics, so vtol-bench sees the whole run.
        self.stats = LoopStats(period_s, window=max(2000, int((cfg.run_for_s or 0.0) * cfg.rate_hz) + 100))
        self.params = ParamSet()
        self.store = ParamStore(Path(cfg.state_dir) / "params.json") if cfg.state_dir else None
        self._pending_texts = [(Severity.WARNING, w) for w in load_into(self.params, self.store)] if self.store else []
        for name, value in cfg.params.items():  # --param: checked by the command line already
            self.params.set(name, value)
        self.core = core = FlightCore(self.params)
        self.mav = codec(self.sysid, self.compid)
        # Lockstep waits for the sim and the peers (GCS links, TCP servers) in one epoll. Realtime sleeps in
        # select(2) on the peers only: its timeout has µs resolution (epoll's has ms), and the sim's frames,
        # which are read at each tick, do not wake the process between ticks.
        sel: Any = selectors.SelectSelector() if cfg.realtime else EpollDispatcher()
        self.signing = Signing(cfg.signing_key)
        self.peers = peers = Peers(sel, self.signing, self.mav, self._on_gcs_message)
        self.simclock = simclock = SimClock(
            period_s, cfg.realtime, self.stats, lambda: core.reset_estimator("Sim restarted: estimator reset")
        )
        self.tlog = TlogWriter(new_log_path(cfg.log_dir, self.sysid)) if cfg.log_dir else None
        self.outbox = outbox = Outbox(self.mav, peers.links, self.tlog, simclock.now, clock.monotonic)
        self.sim = SimLink(cfg.sim_host, cfg.sim_port, self.sysid, period_us=int(round(1e6 / cfg.rate_hz)))
        # AUTOPILOT_VERSION's capability bits say what is served: MAVLink FTP and the mission protocol.
        served = capabilities(cfg.identity, ftp=True, mission=True)
        # Frames only the .tlog gets (the internals at the log rate) come from the log component with their own
        # sequence, so a ground station never sees a gap in the autopilot's sequence numbers.
        self.downlink = downlink = Downlink(
            Builder(self.sysid, cfg.identity, served),
            outbox,
            peers.streams,
            peers.links,
            codec(self.sysid, MAV.MAV_COMP_ID_LOG),
            self.snapshot,
        )
        self.param_service = ParamService(
            self.params, self.mav, self.store, can_write=self._param_veto, on_text=self._text
        )
        mission_store = MissionStore(Path(cfg.state_dir) / "missions.json") if cfg.state_dir else None
        self.missions = MissionService(
            core,
            self.params,
            mission_store,
            wall_time=clock.monotonic,
            on_text=self._text,
            broadcast=outbox.broadcast,
            send_current=lambda: downlink.send_to_all("MISSION_CURRENT"),
        )
        if warning := self.missions.load():
            self._pending_texts.append((Severity.WARNING, warning))
        self.commands = CommandHandler(core, peers.streams, downlink, outbox, cfg.rate_hz, self._request_reboot)
        injector = FailureInjector(self.params, self.sim.send_failure, outbox.statustext)  # gated by SIM_FAIL_EN
        self.commands.table[MAV.MAV_CMD_INJECT_FAILURE] = injector.inject
        self.gcs = GcsService(
            self.sysid,
            self.compid,
            core,
            self.commands,
            self.param_service,
            peers.streams,
            vehicle_time=simclock.now,
            wall_time=clock.monotonic,
            text=outbox.statustext,
            set_signing_key=peers.set_signing_key,
            table=self.params,
            on_gcs_lost=lambda: self.scheduler.run_now("heartbeat"),
            ftp=FtpService(self.params, wall_time=clock.monotonic),
            missions=self.missions,
        )
        watch = SimWatch(self.sim, clock, outbox.statustext)
        tlog = self.tlog
        self.scheduler = Scheduler(
            [
                # task          rate Hz     budget µs  function                                clock
                Task("heartbeat", HEARTBEAT_HZ, 300.0, downlink.heartbeat, EITHER),
                Task("telemetry", cfg.rate_hz, 400.0, self._telemetry),
                Task("params", 50.0, 500.0, self.param_service.poll),
                Task("events", 50.0, 200.0, self._flush_events),
                Task("sim-link", 20.0, 200.0, watch.check, WALL),
                Task("gcs-failsafe", 20.0, 100.0, self.gcs.check_link, WALL),
                Task("links", 20.0, 200.0, peers.housekeeping, WALL),
                Task("params", 20.0, 500.0, self.param_service.poll, WALL),
                Task("missions", 20.0, 200.0, self.missions.poll, WALL),
                Task("events", 20.0, 200.0, self._flush_events, WALL),
                Task("tlog-flush", 1.0, 5000.0, tlog.flush if tlog else (lambda: None), WALL),
            ],
            vehicle_time=simclock.now,
            wall_time=clock.monotonic,
            perf_counter=clock.perf_counter,
            on_error=lambda name, exc: outbox.statustext(
                Severity.ERROR, f"task {name}: {type(exc).__name__}: {exc}"[:50], rate_limited=True
            ),
        )
        script = ScriptRunner(cfg.script, self.commands, outbox) if cfg.script else None
        self.tick = Tick(
            core,
            self.sim,
            simclock,
            watch,
            self.scheduler,
            self.stats,
            script,
            tlog,
            outbox.statustext,
            clock,
            cfg.realtime,
        )
        if not cfg.realtime:
            sel.register(self.sim, selectors.EVENT_READ, self.tick.on_sim_readable)
        for ep in cfg.gcs:
            peers.open(ep)
        self._landed_sent = core.state  # the landed state a ground station was last told of (see _flush_events)
        self.running = True
        self.reboot_request: str | None = None  # "reboot" or "shutdown", once a command asked for it

    # -- what the parts are given ------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        return Snapshot(self.simclock.time_s, self.core.outputs(), self.tick.last_frame, self.stats)

    def _on_gcs_message(self, msg: Any, link: Link) -> None:
        if self.tlog and msg.get_type() != "SETUP_SIGNING":  # the key never reaches the log
            self.tlog.write(msg.get_msgbuf(), self.simclock.time_s)
        try:
            self.gcs.handle(msg, self.outbox.reply_to(link))
        except Exception as exc:  # never let one bad message stop the loop
            self._text(Severity.ERROR, f"GCS msg {msg.get_type()}: {type(exc).__name__}", rate_limited=True)

    def _text(self, severity: int, text: str, rate_limited: bool = False) -> None:
        self.outbox.statustext(Severity(severity), text, rate_limited)

    def _flush_events(self) -> None:
        for sev, text in self._pending_texts:
            self._text(sev, text)
        self._pending_texts.clear()
        for sev, text in self.core.drain_events():
            self._text(sev, text)
        state = self.core.state
        if state != self._landed_sent:
            # A new landed state goes out at once (EXTENDED_SYS_STATE), not at its stream's next slot: a ground
            # station sees the touchdown when the land detector does.
            self._landed_sent = state
            self.downlink.send_now("EXTENDED_SYS_STATE")

    def _telemetry(self) -> None:
        """Each tick: the mission's events first (MISSION_ITEM_REACHED, a changed MISSION_CURRENT, in the tick they
        happen), then the streams due."""
        self.missions.notify()
        self.downlink.run(self.simclock.time_s)

    def _param_veto(self, name: str, value: float) -> tuple[bool, str]:
        if self.core.armed and name.startswith("VEH_"):
            return False, f"{name} can only change while disarmed"
        return True, ""

    def _request_reboot(self, shutdown: bool) -> None:
        self.reboot_request = "shutdown" if shutdown else "reboot"

    # -- running -------------------------------------------------------------------------------------
    def stop(self, *_args: object) -> None:
        self.running = False

    def _running(self) -> bool:
        return self.running and self.reboot_request is None

    def run(self) -> int:
        signal.signal(signal.SIGTERM, self.stop)
        signal.signal(signal.SIGINT, self.stop)
        cfg, clock = self.cfg, self.clock
        end = None if cfg.run_for_s is None else clock.monotonic() + cfg.run_for_s
        try:
            if cfg.realtime:
                run_realtime(
                    self.tick, self.peers.serve, self.scheduler.run_wall, self._running, clock, self.simclock,
                    self.stats, cfg.spin_us, end,
                )  # fmt: skip
            else:
                run_lockstep(self.peers.sel, self.scheduler.run_wall, self._running, clock, cfg.spin_us, end)
        finally:
            self.close()
            # The loop statistics at exit, one JSON line (read by vtol-bench) and the task table.
            print("vtol-autopilot: loop stats " + json.dumps(self.stats.summary()), flush=True)
            print(self.scheduler.table(), flush=True)
        return 0

    def close(self) -> None:
        if self.store:
            self.store.close()
        if self.tlog:
            self.tlog.close()
        self.peers.close()
        self.sim.close()
