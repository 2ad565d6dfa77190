"""The tick: one sensor frame in, one core step, one actuator command out, then the vehicle-clock tasks.

Lockstep: one step per sensor frame, on the frame's sim time; the reply goes to the sim before anything else
(the sim waits for it), then the .tlog and the tasks. Realtime: the loop asks for the newest frame at each tick
and steps on it (zero-order hold). The tick never raises: a core failure holds the last command and is reported
by a rate-limited STATUSTEXT. :class:`SimWatch` times the sim link on the wall clock: it knocks (HEARTBEAT) while
no frames arrive and reports a silent link.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple, cast

from autopilot.core.flight import CoreInputs, FlightCore, Severity

from .clock import Clock
from .clock_hold import ClockHold
from .scheduler import LoopStats, Scheduler
from .script import ScriptRunner
from .simclock import SimClock
from .simlink import SensorFrame, SimLink

SIM_HEARTBEAT_S = 0.5  # wall: how often to knock on the sim's door while no frames arrive
SIM_LOST_S = 1.0  # wall: a silent sim link is reported after this long

Text = Callable[..., None]  # statustext(severity, text, rate_limited=False)


class SimWatch:
    def __init__(self, sim: SimLink, clock: Clock, text: Text) -> None:
        self.sim, self.clock, self.text = sim, clock, text
        self.last_frame_wall: float | None = None
        self.lost_reported = False
        self._knock_wall = 0.0
        self._attach_wall = 0.0

    def heard(self) -> None:
        self.last_frame_wall = self.clock.monotonic()
        if self.lost_reported:
            self.lost_reported = False
            self.text(Severity.NOTICE, "Sim link restored")

    def check(self) -> None:
        """Wall-clock task: knock while the sim is silent, report it lost once."""
        now = self.clock.monotonic()
        last = self.last_frame_wall
        if last is None or now - last > SIM_HEARTBEAT_S:
            if now - self._knock_wall >= SIM_HEARTBEAT_S:
                self._knock_wall = now
                self.sim.send_heartbeat()
        if last is not None and not self.lost_reported and now - last > SIM_LOST_S:
            self.lost_reported = True
            self.text(Severity.CRITICAL, "Sim link lost: no sensor frames")
        sim = self.sim
        if sim.wants_box and sim.box is None and now - self._attach_wall >= SIM_LOST_S:
            self._attach_wall = now  # frames by UDP from a sim that made its mailboxes after this knocked
            sim.attach()


class SimEnd(NamedTuple):
    """The autopilot's end of the sim link: the link, the vehicle clock read from its frames (lockstep or
    realtime), and the wall-clock watch on it."""

    link: SimLink
    clock: SimClock
    watch: SimWatch


class Tick:
    def __init__(
        self,
        core: FlightCore,
        sim: SimEnd,
        scheduler: Scheduler,
        stats: LoopStats,
        script: ScriptRunner | None,
        tlog: Any,
        text: Text,
        clock: Clock,
        hold: ClockHold | None = None,
    ) -> None:
        self.core, self.sim, self.simclock, self.watch = core, sim.link, sim.clock, sim.watch
        self.scheduler, self.stats, self.script, self.tlog = scheduler, stats, script, tlog
        self.text, self.clock, self.realtime = text, clock, sim.clock.realtime
        self.last_frame: SensorFrame | None = None
        self._frame_k = 0  # realtime: the tick that read the last frame
        self.hold = hold  # lockstep: the ground stations the clock waits for (None: it never waits)

    # -- lockstep ------------------------------------------------------------------------------------
    def on_sim_readable(self) -> None:
        """Lockstep: the sim's next frame (one per wake-up; the next select finds any other), once every ground
        station that holds the clock has taken what it was given (waiting here changes wall time only)."""
        perf = self.clock.perf_counter
        parts = self.stats.parts_s
        hold = self.hold
        if hold is not None and hold.backlog:
            t_hold = perf()
            hold.wait()
            parts["clients"] += perf() - t_hold
        t0 = perf()
        frames = self.sim.read_frames(1)
        parts["sim_in"] += perf() - t0
        if frames:
            for f in frames:
                self.lockstep_frame(f)
            self.watch.heard()  # after the reply: the sim waits for that, not for this
        parts["tick"] += perf() - t0  # the whole callback: what the parts leave out is the tick's bookkeeping

    def lockstep_frame(self, f: SensorFrame) -> None:
        perf = self.clock.perf_counter
        t0 = perf()
        simclock = self.simclock
        prev_us = simclock.last_us
        if not simclock.accept(f.time_us):
            self.sim.resend_last()  # the sim lost our reply: answer again, do not step twice
            return
        if prev_us is None or f.time_us < prev_us:
            dt = simclock.period_s
        else:
            dt = simclock.clamp((f.time_us - prev_us) / 1e6)
        self.last_frame = f
        self.step(simclock.offset_s + f.time_us / 1e6, f, dt, True)
        self.stats.add(0.0, (perf() - t0) * 1e6)

    # -- realtime ------------------------------------------------------------------------------------
    def read_latest(self, k: int) -> bool:
        """Realtime, at tick ``k``: the newest sensor frame into ``last_frame``; True if a new one came.

        The sim sends one per period, so the frame waiting is normally the newest and one recv() does. Reading on
        until the socket is empty costs a failing recv() on a cold cache, so it is done only while the frame read is
        older than this tick expects (by half a period or more): after skipped ticks, when the two clocks' phases
        cross, after a sim restart."""
        sim = self.sim
        frames = sim.read_frames(1)
        if not frames:
            return False
        last_us = self.simclock.last_us
        if last_us is not None:
            period_us = cast(int, sim.period_us)  # the autopilot's SimLink always has its period
            expect_us = last_us + (k - self._frame_k) * period_us - period_us // 2
            while frames[-1].time_us < expect_us:
                more = sim.read_frames(1)
                if not more:
                    break
                frames += more
        self._frame_k = k
        self.watch.heard()
        for f in frames:
            self.simclock.accept(f.time_us)
        last = frames[-1]
        if len(frames) > 1 and (last.gps is None or last.battery is None or last.rng is None):
            # The frames read past are dropped (the newest barometer is what the tick needs); a GPS or battery report
            # in one of them is still the newest report of its kind.
            gps = next((f.gps for f in frames[::-1] if f.gps is not None), None)
            battery = next((f.battery for f in frames[::-1] if f.battery is not None), None)
            rng = next((f.rng for f in frames[::-1] if f.rng is not None), None)
            last = last._replace(gps=gps, battery=battery, rng=rng)
        self.last_frame = last
        return True

    def realtime_step(self, k: int, dt_s: float, fresh: bool) -> None:
        self.step(self.simclock.offset_s + k * self.simclock.period_s, self.last_frame, dt_s, fresh)

    # -- both ----------------------------------------------------------------------------------------
    def _core_failed(self, exc: Exception) -> None:
        self.text(Severity.CRITICAL, f"core step failed: {type(exc).__name__}", rate_limited=True)

    def step(self, vehicle_time_s: float, f: SensorFrame | None, dt: float, fresh: bool) -> None:
        self.simclock.time_s = vehicle_time_s
        script = self.script
        if script is not None and script.pending:
            script.run(vehicle_time_s)
        if f is not None and fresh:  # a frame's GPS, battery and IMU reports count once, like its barometer
            inp = CoreInputs(vehicle_time_s, f.press_hpa, f.temp_c, f.gps, f.battery, f.rng, f.imu)
        else:
            inp = CoreInputs(vehicle_time_s, math.nan, f.temp_c if f is not None else math.nan)
        core, stats, perf = self.core, self.stats, self.clock.perf_counter
        t0 = perf()
        if not stats.span_s:
            stats.span_s[:] = [t0, t0]
        done = False
        try:
            u = core.control(inp, dt)
            done = True
        except Exception as exc:  # never raise in the loop: hold the last command and say so
            u = core.u if math.isfinite(core.u) else 0.0
            self._core_failed(exc)
        t1 = perf()
        t2 = t1
        if f is not None:
            buf = self.sim.send_actuator(f.time_us, u, not self.realtime)
            t2 = perf()
        t_fin = t2
        if done:  # the tick after its command, which the sim does not wait for (counted in the "core" part)
            try:
                core.finish()
            except Exception as exc:
                self._core_failed(exc)
            t_fin = perf()
        t3 = t_fin
        if f is not None:
            tlog = self.tlog
            if tlog:
                if fresh:
                    tlog.write_many([m.get_msgbuf() for m in f.raw] + [buf], vehicle_time_s)
                else:
                    tlog.write(buf, vehicle_time_s)
            t3 = perf()
        self.scheduler.run_vehicle(vehicle_time_s)
        t4 = perf()
        parts = stats.parts_s
        parts["core"] += (t1 - t0) + (t_fin - t2)
        parts["sim_out"] += t2 - t1
        parts["tlog"] += t3 - t_fin
        parts["tasks"] += t4 - t3
        stats.span_s[1] = t4
