"""The task table's clocks: a vehicle task at its rate on vehicle time, an either-clock task on vehicle time while the
vehicle clock runs and on wall time only while it stands still (autopilot/shell/scheduler.py)."""

from __future__ import annotations

import pytest

from autopilot.shell.scheduler import EITHER, STALL_S, VEHICLE, LoopStats, Scheduler, Task

pytestmark = pytest.mark.unit


class Clocks:
    def __init__(self) -> None:
        self.vehicle_s = 0.0
        self.wall_s = 100.0


def table(clock: str, rate_hz: float) -> tuple[Scheduler, list[tuple[float, float]], Clocks]:
    clocks, runs = Clocks(), []
    task = Task("t", rate_hz, 1e9, lambda: runs.append((clocks.vehicle_s, clocks.wall_s)), clock)
    return Scheduler([task], lambda: clocks.vehicle_s, lambda: clocks.wall_s, lambda: 0.0), runs, clocks


def ticks(sched: Scheduler, clocks: Clocks, n: int, wall_per_tick_s: float) -> None:
    """``n`` ticks of 10 ms as the tick adds them up (floats: 0.03 - 0.01 < 0.02), and a loop pass after each."""
    for _ in range(n):
        clocks.vehicle_s += 0.01
        clocks.wall_s += wall_per_tick_s
        sched.run_vehicle(clocks.vehicle_s)
        sched.run_wall(clocks.wall_s)


@pytest.mark.parametrize("clock", [VEHICLE, EITHER])
def test_a_50_hz_task_runs_every_second_tick_of_100_hz(clock):
    sched, runs, clocks = table(clock, 50.0)
    ticks(sched, clocks, 1000, 0.0001)  # lockstep, 100 times real time: its wall side never comes due
    assert len(runs) == 500
    gaps = {round(b[0] - a[0], 6) for a, b in zip(runs, runs[1:], strict=False)}
    assert gaps == {0.02}


def test_either_runs_on_wall_time_only_while_the_vehicle_clock_stands_still():
    sched, runs, clocks = table(EITHER, 50.0)
    ticks(sched, clocks, 100, 0.001)
    on_vehicle = len(runs)
    for _ in range(50):  # the sim stalls: no tick for 0.25 s of wall time, the loop passes every 5 ms
        clocks.wall_s += 0.005
        sched.run_wall(clocks.wall_s)
    stalled = runs[on_vehicle:]
    assert on_vehicle == 50 and 10 <= len(stalled) <= 13  # 50 Hz of wall time, on the loop's 5 ms passes
    assert 0.02 <= stalled[0][1] - runs[on_vehicle - 1][1] < 0.025  # the first pass 20 ms after its last run
    assert all(v == pytest.approx(1.0) for v, _ in stalled)  # at the vehicle time it stopped at
    ticks(sched, clocks, 100, 0.001)  # running again: back to vehicle time, one run per two ticks
    assert len(runs) - on_vehicle - len(stalled) == 50


def test_a_task_with_a_stall_time_stays_on_vehicle_time_however_slow_the_ticks():
    """The parameter stream and the events: a lockstep vehicle on a loaded machine (ticks 21 ms of wall time apart,
    longer than the task's 20 ms) runs them on the tick grid alone; on wall time only STALL_S after the clock stopped,
    then at their rate."""
    clocks, runs = Clocks(), []
    task = Task("t", 50.0, 1e9, lambda: runs.append((clocks.vehicle_s, clocks.wall_s)), EITHER, stall_s=STALL_S)
    sched = Scheduler([task], lambda: clocks.vehicle_s, lambda: clocks.wall_s, lambda: 0.0)
    for _ in range(200):  # the loop passes twice a tick: after the tick, and once more before the next frame
        ticks(sched, clocks, 1, 0.015)
        last_tick_wall = clocks.wall_s
        clocks.wall_s += 0.006
        sched.run_wall(clocks.wall_s)
    assert len(runs) == 100 and {round(b[0] - a[0], 6) for a, b in zip(runs, runs[1:], strict=False)} == {0.02}
    for _ in range(200):  # the clock stops: the loop's passes every 5 ms for a second
        clocks.wall_s += 0.005
        sched.run_wall(clocks.wall_s)
    stalled = runs[100:]
    assert STALL_S <= stalled[0][1] - last_tick_wall < STALL_S + 0.006  # not before the stall is a stall
    assert 20 <= len(stalled) <= 26 and all(v == pytest.approx(2.0) for v, _ in stalled)  # then 50 Hz of wall time


def test_the_budget_keeps_an_either_task_s_wall_runs_apart_from_the_tick():
    """vtol-bench's tasks (``<name>``) are what the tick's "tasks" part spent: an either-clock task's runs from the
    loop or at once (run_now) count as ``wall:<name>``."""
    clocks, now = Clocks(), [0.0]

    def work() -> None:
        now[0] += 1e-6 if clocks.wall_s < 200.0 else 1e-3  # 1 us a run on vehicle time, 1 ms on wall time

    task = Task("t", 50.0, 1e9, work, EITHER)
    sched = Scheduler([task], lambda: clocks.vehicle_s, lambda: clocks.wall_s, lambda: now[0])
    ticks(sched, clocks, 100, 0.0001)  # 50 runs after core steps
    clocks.wall_s = 200.0
    for _ in range(3):  # the vehicle clock stands still: 3 runs from the loop, and one at once
        clocks.wall_s += 0.05
        sched.run_wall(clocks.wall_s)
    sched.run_now("t")
    budget = sched.budget_us(100)
    assert budget["t"] == pytest.approx(50 * 1.0 / 100) and budget["wall:t"] == pytest.approx(4 * 1000.0 / 100)


def test_load_is_the_work_over_the_ticks_since_the_last_report():
    stats = LoopStats(0.01)  # 100 Hz: a 10 000 µs period
    assert stats.load_permille() == 0  # before any tick
    for _ in range(50):
        stats.add(0.0, 2500.0)
    assert stats.load_permille() == 250
    assert stats.load_permille() == 250  # asked again before another tick: the same
    for _ in range(10):
        stats.add(0.0, 9000.0)
    assert stats.load_permille() == 900  # the ticks since the last report only
    for _ in range(3):
        stats.add(0.0, 30000.0)  # overruns
    assert stats.load_permille() == 1000
