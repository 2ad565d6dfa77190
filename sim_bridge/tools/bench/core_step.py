"""The flight core's own cost: ``FlightCore.step`` timed per call in-process, during a closed-loop take-off."""

from __future__ import annotations

import statistics
import time
from typing import Any


class _Timed:
    """The core as the loop sees it, with its ``step`` timed per call (the compiled core's methods cannot be
    replaced on it)."""

    def __init__(self, core: Any, times: list[float]) -> None:
        self._core, self._step, self._times = core, core.step, times

    def step(self, inp: Any, dt: float) -> Any:
        t0 = time.perf_counter()
        out = self._step(inp, dt)
        self._times.append(time.perf_counter() - t0)
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self._core, name)


def core_step(steps: int) -> dict:
    """``FlightCore.step`` timed per call: baro zeroing, arm, take-off to 10 m and climb."""
    from sim_bridge.batch.closed_loop import ClosedLoop

    cl = ClosedLoop(seed=1, rate_hz=100.0)
    times: list[float] = []
    cl.core = _Timed(cl.core, times)
    cl.arm_and_takeoff(10.0)
    cl.run_for(max(0.0, steps - len(times)) * cl.dt_s)
    us = sorted(t * 1e6 for t in times)
    return {"median_us": statistics.median(us), "p99_us": us[int(0.99 * (len(us) - 1))], "steps": len(us)}
