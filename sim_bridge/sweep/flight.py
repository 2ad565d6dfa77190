"""One run of a sweep, as a worker flies it: run k's inputs (from the spec), the flight, its row of results.

A run that raises is a row too, ``error`` holding the last line of its traceback: it never stops the sweep.
"""

from __future__ import annotations

import traceback

from sim_bridge.batch.lean import LeanFlight

from .spec import Spec


def _last_line(exc: BaseException) -> str:
    lines = traceback.format_exception_only(type(exc), exc)
    return lines[-1].strip() if lines else type(exc).__name__


def fly_run(spec: Spec, k: int) -> dict:
    """Run ``k``: {run, noise_seed, inputs..., metrics..., vehicle_s (vehicle time flown), passed, error,
    alt_trace_m}."""
    inputs = spec.inputs(k)
    row: dict = {"run": k, "noise_seed": inputs.noise_seed, **inputs.values}
    try:
        if spec.mode == "sitl":
            from .sitl_flight import fly_sitl  # imported on demand: it starts processes

            metrics, trace, vehicle_s = fly_sitl(spec.scenario, inputs)
        else:
            flight = LeanFlight(
                spec.scenario, inputs.truth, inputs.params, inputs.noise_seed, spec.full_loop, inputs.injections
            )
            metrics, trace = flight.fly()
            vehicle_s = flight.ticks / flight.truth.rate_hz
    except Exception as exc:  # recorded, never raised: one bad run must not stop the sweep
        row.update(passed=False, error=_last_line(exc), alt_trace_m=[])
        return row
    row.update(metrics)
    row["vehicle_s"] = vehicle_s
    row["passed"] = all(c.holds(metrics.get(c.metric)) for c in spec.criteria)
    row["error"] = ""
    row["alt_trace_m"] = [float(x) for x in trace]
    return row


def fly_chunk(spec: Spec, runs: list[int]) -> list[dict]:
    """Several runs in one task (fewer, longer tasks keep the scheduler's share small)."""
    return [fly_run(spec, k) for k in runs]
