"""The autopilot's cadence in one table (after ArduPilot's AP_Scheduler), and loop statistics.

Every task runs on vehicle time at its rate; a run longer than its budget is an overrun, counted per task.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Task:
    name: str
    rate_hz: float
    budget_us: float
    fn: Callable[[float], None]
    next_s: float = 0.0
    runs: int = 0
    overruns: int = 0
    max_us: float = 0.0


class Scheduler:
    def __init__(self, tasks: list[Task], on_error: Callable[[str, Exception], None] | None = None) -> None:
        self.tasks = tasks
        self.on_error = on_error
        self.errors = 0

    def run_due(self, vehicle_time_s: float) -> None:
        for task in self.tasks:
            if vehicle_time_s + 1e-9 < task.next_s:
                continue
            period = 1.0 / task.rate_hz
            # Next slot on the task's own grid; after a gap (restart, missed ticks) do not run in a burst.
            task.next_s = (
                max(task.next_s + period, vehicle_time_s + 0.5 * period) if task.runs else vehicle_time_s + period
            )
            t0 = time.perf_counter()
            try:
                task.fn(vehicle_time_s)
            except Exception as exc:  # a task's bug is reported, never allowed to stop the loop
                self.errors += 1
                if self.on_error:
                    self.on_error(task.name, exc)
            us = (time.perf_counter() - t0) * 1e6
            task.runs += 1
            task.max_us = max(task.max_us, us)
            if us > task.budget_us:
                task.overruns += 1

    def table(self) -> str:
        lines = [f"{'task':<16}{'rate Hz':>8}{'budget us':>10}{'runs':>9}{'overruns':>9}{'max us':>9}"]
        for t in self.tasks:
            lines.append(f"{t.name:<16}{t.rate_hz:>8g}{t.budget_us:>10g}{t.runs:>9}{t.overruns:>9}{t.max_us:>9.0f}")
        return "\n".join(lines)


@dataclass
class LoopStats:
    """Lateness of each tick against its deadline (realtime) and the work per tick, in µs."""

    period_s: float
    window: int = 2000
    lateness_us: list = field(default_factory=list)
    work_us: list = field(default_factory=list)
    ticks: int = 0
    missed: int = 0
    overruns: int = 0
    dt_clamps: int = 0

    def add(self, lateness_us: float, work_us: float) -> None:
        self.ticks += 1
        if work_us > self.period_s * 1e6:
            self.overruns += 1
        for buf, v in ((self.lateness_us, lateness_us), (self.work_us, work_us)):
            buf.append(v)
            if len(buf) > self.window:
                del buf[: len(buf) - self.window]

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
