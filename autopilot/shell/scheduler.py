"""The autopilot's cadence in one table (after ArduPilot's AP_Scheduler), and the loop statistics.

Every periodic job is a task with a rate, a time budget and overrun counts. A task runs on the vehicle clock
(after each core step), on the wall clock (from the loop, whatever the sim does), or on either: the heartbeat
goes out once a second of vehicle time and also once a second of wall time, so a ground station sees the
vehicle while the sim is stalled or slow, and both periods restart whenever it goes out. An either-clock task with a
``stall_s`` (the parameter stream, the events) runs on wall time only once the vehicle clock has stood still that long:
while the clock moves, however slowly, it runs on vehicle time alone, so a lockstep flight's .tlog does not depend on
the machine's speed.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

VEHICLE, WALL, EITHER = "vehicle", "wall", "either"
STALL_S = 0.5  # a vehicle clock that has not moved for this long of wall time has stalled (a lockstep tick, even on a
# loaded machine, takes milliseconds)
TICK_PARTS = ("sim_in", "core", "sim_out", "tlog", "tasks")  # a lockstep tick's parts, in order (.tick.Tick)
LOOP_PARTS = (
    *TICK_PARTS,
    "tick",
    "clients",
    "callbacks",
    "wall_tasks",
)  # and the lockstep loop's (.loops.run_lockstep)


@dataclass
class Task:
    name: str
    rate_hz: float
    budget_us: float
    fn: Callable[[], None]
    clock: str = VEHICLE
    next_s: float = 0.0  # the next run on the task's clock (VEHICLE or WALL)
    last_vehicle_s: float = -math.inf  # EITHER: when it last ran, on each clock
    last_wall_s: float = -math.inf
    stall_s: float = 0.0  # EITHER: runs on wall time only after the vehicle clock stood still this long (0: any time)
    runs: int = 0
    overruns: int = 0
    max_us: float = 0.0
    total_s: float = 0.0  # the wall time of its runs on the vehicle clock (vtol-bench's per-tick budget)
    wall_total_s: float = 0.0  # ... and of its runs on the wall clock or at once (run_now): outside the tick
    period_s: float = field(init=False)
    either: bool = field(init=False)

    def __post_init__(self) -> None:
        self.period_s = 1.0 / self.rate_hz
        self.either = self.clock == EITHER


class Scheduler:
    """Runs the due tasks of a clock; a task that raises is counted and reported, never allowed to stop the loop."""

    def __init__(
        self,
        tasks: list[Task],
        vehicle_time: Callable[[], float],
        wall_time: Callable[[], float],
        perf_counter: Callable[[], float],
        on_error: Callable[[str, Exception], None] | None = None,
    ) -> None:
        self.tasks = tasks
        self._vehicle = [t for t in tasks if t.clock in (VEHICLE, EITHER)]
        self._wall = [t for t in tasks if t.clock in (WALL, EITHER)]
        self._by_name = {t.name: t for t in tasks if t.clock == EITHER}
        self.vehicle_time, self.wall_time, self.perf_counter = vehicle_time, wall_time, perf_counter
        self.on_error = on_error
        self.errors = 0
        self._wall_next = -math.inf  # the earliest wall time any wall task can be due: most passes stop here
        self._ticked = False  # a tick since the last wall pass, and the wall time of the first pass after the last tick
        self._tick_wall_s = -math.inf  # (before the first tick the clock stands still: a stall from the start)

    def run_vehicle(self, t_s: float) -> None:
        """After each core step, at vehicle time ``t_s``."""
        self._ticked = True
        for task in self._vehicle:
            if task.either:
                if t_s - task.last_vehicle_s + 1e-9 >= task.period_s:  # (vehicle times are sums of ticks: rounded)
                    self._run_either(task, t_s, self.wall_time())
            elif t_s + 1e-9 >= task.next_s:
                self._reschedule(task, t_s)
                self._run(task)

    def run_wall(self, now_s: float) -> None:
        """From the loop (every pass), at wall time ``now_s``."""
        if self._ticked:
            self._ticked, self._tick_wall_s = False, now_s
        if now_s < self._wall_next:
            return
        for task in self._wall:
            if task.either:
                if now_s - task.last_wall_s >= task.period_s and now_s - self._tick_wall_s >= task.stall_s:
                    self._run_either(task, self.vehicle_time(), now_s, True)
            elif now_s + 1e-9 >= task.next_s:
                self._reschedule(task, now_s)
                self._run(task, True)
        self._wall_next = min(
            (self._wall_due(t) if t.either else t.next_s - 1e-9 for t in self._wall), default=math.inf
        )

    def _wall_due(self, task: Task) -> float:
        """An either-clock task's next look on the wall clock: a period after its last run, and not before the vehicle
        clock has stood still for its ``stall_s``."""
        return max(task.last_wall_s + task.period_s, self._tick_wall_s + task.stall_s)

    def run_now(self, name: str) -> None:
        """An either-clock task at once (an event that must be reported now); its periods restart."""
        self._run_either(self._by_name[name], self.vehicle_time(), self.wall_time(), True)

    @staticmethod
    def _reschedule(task: Task, now_s: float) -> None:
        period = task.period_s
        # The next slot on the task's own grid; after a gap (restart, missed ticks) no burst to catch up.
        task.next_s = max(task.next_s + period, now_s + 0.5 * period) if task.runs else now_s + period

    def _run_either(self, task: Task, vehicle_s: float, wall_s: float, off_tick: bool = False) -> None:
        task.last_vehicle_s, task.last_wall_s = vehicle_s, wall_s
        self._run(task, off_tick)

    def _run(self, task: Task, off_tick: bool = False) -> None:
        t0 = self.perf_counter()
        try:
            task.fn()
        except Exception as exc:  # a task's bug is reported, never allowed to stop the loop
            self.errors += 1
            if self.on_error:
                self.on_error(task.name, exc)
        took_s = self.perf_counter() - t0
        us = took_s * 1e6
        if off_tick:
            task.wall_total_s += took_s
        else:
            task.total_s += took_s
        task.runs += 1
        task.max_us = max(task.max_us, us)
        if us > task.budget_us:
            task.overruns += 1

    def budget_us(self, ticks: int) -> dict[str, float]:
        """Each task's wall time per tick (µs) over ``ticks`` ticks: its runs after a core step as ``<name>`` (part of
        the tick's "tasks"), its runs from the loop or at once as ``wall:<name>`` (an either-clock task has both)."""
        n = max(ticks, 1)
        out: dict[str, float] = {}
        for t in self.tasks:
            if t.clock != WALL:
                out[t.name] = t.total_s / n * 1e6
            if t.clock != VEHICLE:
                out[f"wall:{t.name}"] = t.wall_total_s / n * 1e6
        return out

    def table(self) -> str:
        lines = [f"{'task':<16}{'clock':>8}{'rate Hz':>8}{'budget us':>10}{'runs':>9}{'overruns':>9}{'max us':>9}"]
        for t in self.tasks:
            lines.append(
                f"{t.name:<16}{t.clock:>8}{t.rate_hz:>8g}{t.budget_us:>10g}{t.runs:>9}{t.overruns:>9}{t.max_us:>9.0f}"
            )
        return "\n".join(lines)


@dataclass
class LoopStats:
    """Lateness of each tick against its deadline (realtime) and the work per tick, in µs."""

    period_s: float
    window: int = 2000
    # the last ``window`` ticks' figures (a deque: a list trimmed from the front moved the whole window every tick)
    lateness_us: deque = field(init=False)
    work_us: deque = field(init=False)
    ticks: int = 0
    missed: int = 0
    overruns: int = 0
    dt_clamps: int = 0
    # vtol-bench's per-tick budget: wall seconds summed per part of the tick (see .tick.Tick), and the span of
    # perf-counter time from the first tick's start to the last one's end
    parts_s: dict = field(default_factory=lambda: dict.fromkeys(LOOP_PARTS, 0.0))
    span_s: list = field(default_factory=list)
    work_sum_us: float = 0.0  # every tick's work, summed: SYS_STATUS.load over the ticks since the last report
    _load_at: tuple = (0, 0.0, 0)  # (ticks, work_sum_us, permille) at the last report

    def __post_init__(self) -> None:
        self.lateness_us = deque(maxlen=self.window)
        self.work_us = deque(maxlen=self.window)

    def add(self, lateness_us: float, work_us: float) -> None:
        self.ticks += 1
        if work_us > self.period_s * 1e6:
            self.overruns += 1
        self.lateness_us.append(lateness_us)
        self.work_us.append(work_us)
        self.work_sum_us += work_us

    def budget_us(self) -> dict[str, float]:
        """Each part's wall time per tick (µs), and ``wait``: the rest of the span between ticks."""
        n = max(self.ticks, 1)
        out = {name: total / n * 1e6 for name, total in self.parts_s.items() if total}
        if "callbacks" in out:  # the loop's callbacks: the sim's frames (the tick) and the ground stations' datagrams
            tick = out.pop("tick", 0.0)
            out["tick_other"] = max(0.0, tick - sum(out.get(name, 0.0) for name in TICK_PARTS))
            out["gcs_in"] = max(0.0, out.pop("callbacks") - tick - out.get("clients", 0.0))
        if len(self.span_s) == 2:
            out["wait"] = max(0.0, (self.span_s[1] - self.span_s[0]) / n * 1e6 - sum(out.values()))
        return out

    def load_permille(self) -> int:
        """Loop utilisation over the ticks since the last call (SYS_STATUS.load, 0..1000): two sums, not a walk of
        the window (the 200 newest ticks' sum took 18 µs); asked again before a tick, the same answer."""
        ticks, sum_us, permille = self._load_at
        n = self.ticks - ticks
        if n > 0:
            permille = int(min(1000.0, (self.work_sum_us - sum_us) / n / (self.period_s * 1e6) * 1000.0))
            self._load_at = (self.ticks, self.work_sum_us, permille)
        return permille

    def summary(self) -> dict:
        lat = np.asarray(self.lateness_us) if self.lateness_us else np.zeros(1)
        work = np.asarray(self.work_us) if self.work_us else np.zeros(1)
        return {
            "ticks": self.ticks,
            "missed": self.missed,
            "overruns": self.overruns,
            "dt_clamps": self.dt_clamps,
            "lateness_p50_us": float(np.percentile(lat, 50)),
            "lateness_p99_us": float(np.percentile(lat, 99)),
            "lateness_max_us": float(np.max(lat)),
            "work_p50_us": float(np.percentile(work, 50)),
            "load_permille": int(min(1000.0, float(np.mean(work)) / (self.period_s * 1e6) * 1000.0)),
        }
