"""``vtol-sweep --bench``: runs per second with 1 and 2 workers, the speed-up, and the lean loop's real-time factor.

The real-time factor is one worker's: vehicle seconds flown per wall second of a 60 s lean flight (take off to
10 m and hold), the best of five. The sweep figures time a 10 m takeoff-and-hold sweep on an embedded
LocalCluster, from the first task submitted to the last result (the cluster's start is not counted).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from sim_bridge.batch.lean import LeanFlight, Scenario

from .spec import parse

FLIGHT_S = 60.0
HOLD_STARTS_S = 6.2  # the pre-arm wait and the climb to 10 m before the hold
BENCH_SPEC = {
    "sweep": {"scenario": "takeoff", "seed": 1},
    # A fixed schedule (take off at 3 s, 12 s of flight): every run flies the same vehicle time, so runs/s measures
    # the machine, not how soon a controller reaches its band (a waiting run used to fly on to its timeout).
    "scenario": {"alt_m": 10.0, "step_s": 12.0},
    "vary": {"sim.mass": {"uniform": [2.3, 2.7]}, "sim.baro_noise": {"uniform": [0.05, 0.2]}},
}


def realtime_factor(repeats: int = 5) -> dict:
    """Vehicle s per wall s of one lean flight lasting ``FLIGHT_S`` of vehicle time (best of ``repeats``)."""
    flight = LeanFlight(Scenario("takeoff", 10.0, hold_s=FLIGHT_S - HOLD_STARTS_S))
    best, vehicle_s = 0.0, 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        flight.fly()
        wall = time.perf_counter() - t0
        vehicle_s = flight.ticks / flight.truth.rate_hz
        best = max(best, vehicle_s / wall)
    return {"vehicle_s": vehicle_s, "realtime_factor": best}


def sweep_rate(runs: int, workers: int) -> tuple[float, float]:
    """(runs/s, vehicle s per wall s and worker) of the bench sweep on ``workers`` workers."""
    from .runner import open_client, run_sweep

    spec = parse({**BENCH_SPEC, "sweep": {**BENCH_SPEC["sweep"], "runs": runs}})
    client, cluster = open_client(workers, None)  # the sweep's own embedded cluster
    try:
        client.submit(sum, [1]).result()  # the workers are up
        with tempfile.TemporaryDirectory() as tmp:
            res = run_sweep(spec, Path(tmp), progress=False, client=client)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return res.summary["runs_per_s"], res.summary["realtime_factor_per_worker"]


def run_bench(runs: int = 200) -> dict:
    rtf = realtime_factor()
    (one, rtf_one), (two, rtf_two) = sweep_rate(runs, 1), sweep_rate(runs, 2)
    out = {
        "runs": runs,
        "runs_per_s_1_worker": one,
        "runs_per_s_2_workers": two,
        "speedup": two / one,
        "sweep_realtime_factor_per_worker_1": rtf_one,
        "sweep_realtime_factor_per_worker_2": rtf_two,
        "flight_vehicle_s": rtf["vehicle_s"],
        "realtime_factor_1_worker": rtf["realtime_factor"],
    }
    out["text"] = (
        f"vtol-sweep --bench: {runs} runs (takeoff to 10 m, 12 s of flight): {one:.1f} runs/s on 1 worker, "
        f"{two:.1f} runs/s on 2 (speed-up {two / one:.2f}; per worker {rtf_one:.0f}x and {rtf_two:.0f}x real time "
        f"in the sweep); one worker flies a {rtf['vehicle_s']:.0f} s flight at {rtf['realtime_factor']:.0f}x real time"
    )
    return out
