"""The flight core's own cost: ``FlightCore.step`` timed per call in-process, during a closed-loop take-off."""

from __future__ import annotations

import statistics
import time


def core_step(steps: int) -> dict:
    """``FlightCore.step`` timed per call: baro zeroing, arm, take-off to 10 m and climb."""
    from sim_bridge.batch.closed_loop import ClosedLoop, CoreView

    cl = ClosedLoop(seed=1, rate_hz=100.0)
    times: list[float] = []
    step = cl.core.step
    clock = time.perf_counter

    def timed(inp, dt):
        t0 = clock()
        out = step(inp, dt)
        times.append(clock() - t0)
        return out

    cl.core = view = CoreView(cl.core)
    view.step = timed
    cl.arm_and_takeoff(10.0)
    cl.run_for(max(0.0, steps - len(times)) * cl.dt_s)
    us = sorted(t * 1e6 for t in times)
    return {"median_us": statistics.median(us), "p99_us": us[int(0.99 * (len(us) - 1))], "steps": len(us)}
