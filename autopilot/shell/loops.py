"""The autopilot's two main loops, on an injected clock (DESIGN.md section 3).

Lockstep: wait for the sim's next frame (or any ground-station datagram) in one epoll; with a spin budget,
busy-wait for it first (a sim running flat out on another core answers faster than a sleeping core wakes; a paced
sim makes the spins time out, and then they back off). Every pass runs the wall-clock tasks.

Realtime: one wake-up per tick. Sleep to the deadline (``time.sleep``: an absolute deadline on the monotonic clock,
as the empty loop that measures the machine's floor in vtol-bench sleeps), read the sim's newest frame and step on
it, then serve what the ground stations sent since the last tick without waiting (ArduPilot reads its GCS links
once a loop, after the fast tasks). Neither the sim's frames nor a ground station wakes the process between ticks.
With a spin budget the loop sleeps to the timer's median lateness (of the last 64 wake-ups, plus a margin, at most
the budget) before the deadline and spins the rest. A missed tick is counted and
skipped, never caught up in a burst; the step after skipped ticks covers the time they took.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

from autopilot.wire.spin import SpinWait

from .clock import Clock
from .dispatch import EpollDispatcher
from .scheduler import LoopStats
from .simclock import SimClock

SPIN_MARGIN_S = 0.00002  # realtime spin: this much beyond the timer's median lateness


def run_lockstep(
    dispatcher: EpollDispatcher,
    wall_tasks: Callable[[float], None],
    running: Callable[[], bool],
    clock: Clock,
    spin_us: int,
    end: float | None,
    stats: LoopStats,
    sim: Any = None,  # the SimLink, when it may meet the sim in its mailboxes (autopilot.wire.shm)
) -> None:
    spin = SpinWait(spin_us * 1e-6, clock.perf_counter)
    poll, callbacks = dispatcher.poll, dispatcher.callbacks
    poll_now, wait = lockstep_polls(poll, sim)
    monotonic, perf = clock.monotonic, clock.perf_counter
    parts = stats.parts_s  # the per-tick budget: what the loop spends besides the sim's frames (.tick.Tick's parts)
    while running():
        for fd, _events in spin.wait(poll_now) or wait():
            fn = callbacks.get(fd)  # an earlier callback may have closed and unregistered it
            if fn is not None:
                t0 = perf()
                fn()
                parts["callbacks"] += perf() - t0
        now = monotonic()
        t0 = perf()
        wall_tasks(now)
        parts["wall_tasks"] += perf() - t0
        if end is not None and now >= end:
            break


def lockstep_polls(poll: Callable[[float], list], sim: Any) -> tuple[Callable[[], list], Callable[[], list]]:
    """The lockstep loop's two looks at its descriptors: (now, without waiting; wait, up to 20 ms). With the sim's
    mailboxes, a frame waiting in them reads as the sim's socket ready, and the wait tells the sim to ring."""
    if sim is None or not sim.wants_box:
        return functools.partial(poll, 0), functools.partial(poll, 0.02)
    sim_ready = [(sim.fileno(), 1)]
    n = [0]

    def now() -> list:  # the mailbox's word every time, the sockets (the ground stations, a knock) one time in 8
        if sim.frame_waiting():
            return sim_ready
        n[0] += 1
        return [] if n[0] & 7 else poll(0)

    def wait() -> list:
        box = sim.box
        if box is None:
            return poll(0.02)
        box.ap_sleeping(True)
        try:
            return now() or poll(0.02)
        finally:
            box.ap_sleeping(False)

    return now, wait


def run_realtime(
    tick: Any,  # read_latest(k) -> fresh; realtime_step(k, dt_s, fresh) (see .tick.Tick)
    serve_peers: Callable[[float], bool],
    wall_tasks: Callable[[float], None],
    running: Callable[[], bool],
    clock: Clock,
    simclock: SimClock,
    stats: LoopStats,
    spin_us: int,
    end: float | None,
) -> None:
    monotonic, sleep = clock.monotonic, clock.sleep
    period_s = simclock.period_s
    t0 = monotonic()
    k = 0
    last_k = -1
    spin_max = spin_us * 1e-6
    spin_s, wakes = spin_max, []
    while running():
        deadline = t0 + k * period_s
        target = deadline - spin_s
        wait = target - monotonic()
        if wait > 0.0:
            sleep(wait)  # to the deadline (less the spin), as the machine's floor in vtol-bench sleeps
            if spin_max:
                wakes.append(monotonic() - target)
                if len(wakes) == 64:
                    wakes.sort()
                    spin_s = min(max(wakes[32] + SPIN_MARGIN_S, SPIN_MARGIN_S), spin_max)
                    wakes.clear()
        while monotonic() < deadline:
            pass
        start = monotonic()
        fresh = tick.read_latest(k)
        wall_tasks(start)
        # After skipped ticks the step covers all of the time since the last one (clamped, and counted).
        dt = period_s if last_k < 0 else simclock.clamp((k - last_k) * period_s)
        last_k = k
        tick.realtime_step(k, dt, fresh)
        done = monotonic()
        stats.add((start - deadline) * 1e6, (done - start) * 1e6)
        serve_peers(0.0)  # what the ground stations sent since the last tick, once a tick (ArduPilot's GCS input)
        k += 1
        behind = monotonic() - (t0 + k * period_s)
        if behind > 0.0:
            missed = int(behind // period_s) + 1
            stats.missed += missed
            k += missed  # skip, never catch up in a burst
        if end is not None and done >= end:
            break
