"""The autopilot process's composition root: the services (:func:`.services.build_services`, the one wiring the
unit tests use too) plus the sockets, the scheduler and the loops.

What each part owns: :mod:`.peers` the ground-station links and their sockets, :mod:`.inbound` every message
received, :mod:`.outbox` every frame sent (and its numbering), :mod:`.texts` every STATUSTEXT, :mod:`.simlink` and
:mod:`.simclock` the sim link and the vehicle clock, :mod:`.tick` one core step per frame, :mod:`.clock_hold` the
lockstep clock's wait for the ground stations that must not lose a message, :mod:`.scheduler` every
periodic job on the vehicle and the wall clock, :mod:`.downlink` / :mod:`.telemetry` / :mod:`.streams` the
telemetry, :mod:`.commands` / :mod:`.targets` / :mod:`.gcs` / :mod:`.presence` / :mod:`.param_service` /
:mod:`.mission_service` / :mod:`.ftp` / :mod:`.log_service` the services, :mod:`.loops` the lockstep and realtime
loops, :mod:`.tlog` the .tlog and :mod:`.onboard_log` the .bin logs. Nothing imports this module but the CLI (and
tests).
"""

from __future__ import annotations

import json
import selectors
import signal
from pathlib import Path
from typing import Any

from autopilot.core import design
from autopilot.core.flight import FlightCore, Severity
from autopilot.core.params import ParamSet
from autopilot.wire.dialect import MAV, codec
from autopilot.wire.heap import freeze_startup
from autopilot.wire.instance import period_us
from autopilot.wire.param_file import PARAM_FILE_NAME
from autopilot.wire.signing import Signing

from .clock import SYSTEM_CLOCK, Clock
from .clock_hold import ClockHold
from .config import VehicleConfig
from .design_store import DesignStore
from .dispatch import EpollDispatcher
from .identity import capabilities
from .links import Link
from .loops import run_lockstep, run_realtime
from .mission_store import MissionStore
from .onboard_log import LOG_RATE_HZ, MB, LogFolder
from .param_service import ParamStore, load_into
from .peers import Peers
from .scheduler import EITHER, STALL_S, WALL, LoopStats, Scheduler, Task
from .script import ScriptRunner
from .services import Context, Hooks, Services, Storage, build_services
from .simclock import SimClock
from .simlink import SimLink
from .streams import HEARTBEAT_HZ
from .telemetry import Builder, Snapshot
from .tick import SimEnd, SimWatch, Tick
from .tlog import TlogCap, TlogWriter, new_log_path


class Vehicle:
    def __init__(self, cfg: VehicleConfig, clock: Clock = SYSTEM_CLOCK) -> None:
        self.cfg, self.clock = cfg, clock
        self.sysid, self.compid = cfg.sysid, MAV.MAV_COMP_ID_AUTOPILOT1
        period_s = 1.0 / cfg.rate_hz
        # A timed run (--run-for) keeps every tick's statistics, so vtol-bench sees the whole run.
        self.stats = LoopStats(period_s, window=max(2000, int((cfg.run_for_s or 0.0) * cfg.rate_hz) + 100))
        self.param_table = ParamSet()
        self.store = ParamStore(Path(cfg.state_dir) / PARAM_FILE_NAME) if cfg.state_dir else None
        warnings = load_into(self.param_table, self.store) if self.store else []
        for name, value in cfg.params.items():  # --param: checked by the command line already
            self.param_table.set(name, value)
        # Lockstep: the filters' design from the machine's earlier vehicles when it is there (no SciPy import; a new
        # design in flight costs wall time only). Realtime: SciPy at once and no files, since a parameter set in
        # flight designs them again on a tick, which may wait on neither.
        if cfg.realtime:
            design.use_store(None)
            design.preload()
        else:
            design.use_store(DesignStore.default())
        self.core = core = FlightCore(self.param_table, cfg.identity.modes)
        self.mav = codec(self.sysid, self.compid)
        self.signing = Signing(cfg.signing_key)
        self.simclock = simclock = SimClock(
            period_s, cfg.realtime, self.stats, lambda: core.reset_estimator("Sim restarted: estimator reset")
        )
        self.tlog = None
        if cfg.log_dir:
            cap = TlogCap(cfg.log_dir, self.sysid, lambda: self.param_table["LOG_MAX_MB"] * MB)
            self.tlog = TlogWriter(new_log_path(cfg.log_dir, self.sysid), cap=cap)
        self.sim = SimLink(cfg.sim_host, cfg.sim_port, self.sysid, period_us(cfg.rate_hz), cfg.spins_in_lockstep)
        self.links: list[Link] = []  # the live list of ground-station links (the peers add and prune them)
        self.hold: ClockHold | None = None
        self.services = services = self._build_services()
        self.hold = self._clock_hold()
        for warning in warnings:
            services.texts.later(Severity.WARNING, warning)
        if mission_warning := services.missions.load():
            services.texts.later(Severity.WARNING, mission_warning)
        # Lockstep waits for the sim and the peers (GCS links, TCP servers) in one epoll. Realtime sleeps to its
        # deadlines and looks at the peers once a tick without waiting (select(2), timeout 0; .loops), so neither
        # they nor the sim's frames, which are read at each tick, wake the process between ticks.
        sel: Any = selectors.SelectSelector() if cfg.realtime else EpollDispatcher()
        self.peers = Peers(
            sel, self.signing, self.mav, self.links, services.streams, services.inbound.receive, self.hold
        )
        watch = SimWatch(self.sim, clock, services.texts.say)
        self.scheduler = self._scheduler(watch)
        script = ScriptRunner(cfg.script, services.commands, services.outbox) if cfg.script else None
        sim_end = SimEnd(self.sim, simclock, watch)
        self.tick = Tick(
            core, sim_end, self.scheduler, self.stats, script, self.tlog, services.texts.say, clock, self.hold
        )
        if not cfg.realtime:
            sel.register(self.sim, selectors.EVENT_READ, self.tick.on_sim_readable)
        for ep in cfg.gcs:
            self.peers.open(ep)
        for ep in cfg.gcs_sync:
            self.peers.open(ep, sync=True)
        self.running = True
        self.reboot_request: str | None = None  # "reboot" or "shutdown", once a command asked for it

    def _build_services(self) -> Services:
        cfg, clock = self.cfg, self.clock
        ctx = Context(self.sysid, self.compid, cfg.rate_hz, self.simclock.now, clock.monotonic)
        hooks = Hooks(
            request_reboot=self._request_reboot,
            set_signing_key=lambda key: self.peers.set_signing_key(key),
            on_gcs_lost=lambda: self.scheduler.run_now("heartbeat"),
            forward_failure=self.sim.send_failure,
            timesync=lambda msg, link: self.hold.timesync(msg, link) if self.hold is not None else None,
        )
        mission_store = MissionStore(Path(cfg.state_dir) / "missions.json") if cfg.state_dir else None
        # AUTOPILOT_VERSION's capability bits say what is served: MAVLink FTP and the mission protocol.
        builder = Builder(self.sysid, cfg.identity, capabilities(cfg.identity, ftp=True, mission=True),
                          fence=self.core.fence.sys_status)  # fmt: skip
        logs = LogFolder(Path(cfg.log_dir) / f"bin-{self.sysid}") if cfg.log_dir else None
        storage = Storage(self.store, mission_store, self.tlog, logs)
        return build_services(
            self.core, self.param_table, ctx, self.mav, self.links, builder, self.snapshot, hooks, storage
        )

    def _clock_hold(self) -> ClockHold | None:
        """Lockstep: the ground stations that must not lose a message hold the clock (:mod:`.clock_hold`); realtime
        never waits, and a timeout of 0 turns the hold off."""
        cfg, outbox = self.cfg, self.services.outbox
        if cfg.realtime or cfg.gcs_sync_timeout_s <= 0.0:
            return None

        def mark(link: Link, count: int) -> None:  # a TIMESYNC request: the frames (UDP) or bytes (TCP) it was given
            outbox.send(self.mav.timesync_encode(0, count), link)

        return ClockHold(cfg.gcs_sync_timeout_s, self.clock.monotonic, mark, self.services.texts.say)

    def _scheduler(self, watch: SimWatch) -> Scheduler:
        services, tlog, rate_hz = self.services, self.tlog, self.cfg.rate_hz
        downlink, param_service, events = services.downlink, services.param_service, services.events
        offboard = services.offboard  # PX4's offboard stream: its loss timer (only under that identity)
        extra = [Task("offboard-loss", 20.0, 100.0, offboard.check_link, WALL)] if offboard else []
        return Scheduler(
            [
                # task          rate Hz     budget µs  function                                clock
                Task("heartbeat", HEARTBEAT_HZ, 300.0, downlink.heartbeat, EITHER),
                Task("telemetry", rate_hz, 400.0, self._telemetry),
                # The parameter stream and the events go out on vehicle time, and on wall time only once the vehicle
                # clock has stood still for STALL_S (a stalled sim): in lockstep a wall-clock flush between two slow
                # ticks would put a STATUSTEXT before or after a tick's frames as the machine's speed has it.
                Task("params", 50.0, 500.0, param_service.poll, EITHER, stall_s=STALL_S),
                Task("events", 50.0, 200.0, events.flush, EITHER, stall_s=STALL_S),
                Task("sim-link", 20.0, 200.0, watch.check, WALL),
                Task("gcs-failsafe", 20.0, 100.0, services.presence.check_link, WALL),
                Task("stick-failsafe", 20.0, 100.0, services.sticks.check_link, WALL),
                Task("links", 20.0, 200.0, self.peers.housekeeping, WALL),
                Task("missions", 20.0, 200.0, services.missions.poll, WALL),
                Task("tlog-flush", 1.0, 5000.0, tlog.flush if tlog else (lambda: None), WALL),
                Task("onboard-log", LOG_RATE_HZ, 300.0, services.onboard_log.run),
                Task("log-flush", 2.0, 5000.0, services.onboard_log.flush, WALL),
                Task("log-download", 100.0, 500.0, services.logs.poll, WALL),
            ]
            + extra,
            vehicle_time=self.simclock.now,
            wall_time=self.clock.monotonic,
            perf_counter=self.clock.perf_counter,
            on_error=lambda name, exc: services.texts.say(
                Severity.ERROR, f"task {name}: {type(exc).__name__}: {exc}"[:50], rate_limited=True
            ),
        )

    # -- what the parts are given ------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        return Snapshot(self.simclock.time_s, self.core.outputs(), self.tick.last_frame, self.stats)

    def _telemetry(self) -> None:
        """Each tick: the IMU's report to its monitor (RAW_IMU, VIBRATION and the log's IMU rows are built from every
        report), the mission's events (MISSION_ITEM_REACHED, a changed MISSION_CURRENT, in the tick they happen), then
        the streams due."""
        frame = self.tick.last_frame
        if frame is not None:
            self.services.downlink.builder.imu_monitor.observe(frame.imu)
        self.services.missions.notify()
        self.services.downlink.run(self.simclock.time_s)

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
        freeze_startup()
        try:
            if cfg.realtime:
                run_realtime(
                    self.tick, self.peers.serve, self.scheduler.run_wall, self._running, clock, self.simclock,
                    self.stats, cfg.spin_us, end,
                )  # fmt: skip
            else:
                run_lockstep(
                    self.peers.sel, self.scheduler.run_wall, self._running, clock, cfg.spin_us, end, self.stats,
                    self.sim,
                )  # fmt: skip
        finally:
            self.close()
            # The loop statistics at exit, one JSON line (read by vtol-bench) and the task table.
            summary = self.stats.summary()
            summary["budget_us"] = self.stats.budget_us()
            summary["tasks_us"] = self.scheduler.budget_us(self.stats.ticks)
            print("vtol-autopilot: loop stats " + json.dumps(summary), flush=True)
            print(self.scheduler.table(), flush=True)
        return 0

    def close(self) -> None:
        if self.store:
            self.store.close()
        if self.tlog:
            self.tlog.close()
        self.services.onboard_log.close()
        self.services.logs.close()
        self.peers.close()
        self.sim.close()
