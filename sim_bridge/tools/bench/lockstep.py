"""The lockstep figure: a full seeded flight of the real sim + autopilot pair, as ``vtol-sitl --speed 0`` runs
one instance, timed from the first frame the sim serves to its end."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from autopilot.wire.profiling import PROFILE_ENV

from .harness import LOOP_STATS_RE, SIM_SUMMARY_RE, BenchError, Run, json_line, wait_for

SCRIPT = "arm@2,takeoff:10@3,land@40"


def tlog_max_alt(log_dir: Path) -> float | None:
    """Highest estimated altitude in the run's tlog (LOCAL_POSITION_NED): proof that a flight happened."""
    from gcs_scripts.tlogframes import messages

    best = None
    for path in log_dir.glob("*.tlog"):
        for m in messages(path, ["LOCAL_POSITION_NED"]):
            best = -m.z if best is None else max(best, -m.z)
    return best


@contextlib.contextmanager
def profiled(folder: Path | None) -> Iterator[None]:
    """The processes started inside inherit ``VTOL_PROFILE_DIR`` (nothing without a folder)."""
    if folder is None:
        yield
        return
    os.environ[PROFILE_ENV] = str(folder)
    try:
        yield
    finally:
        del os.environ[PROFILE_ENV]


# --sensors: what the pair runs with. "default": the sim's defaults (barometer, GPS, battery, rangefinder), nothing
# fused beyond the barometer; "baro": the barometer alone; "all": every sensor, GPS altitude and rangefinder fused.
SENSORS = {
    "default": ([], []),
    "baro": (["--no-gps", "--no-rng", "--no-battery"], []),
    "all": ([], ["--param", "ALT_SRC_GPS=1", "--param", "ALT_SRC_RNG=1"]),
}


def run_lockstep(
    duration_s: float,
    rate_hz: float = 100.0,
    spin_us: int = 0,
    sensors: str = "default",
    sim_args: tuple = (),
    profile_dir: Path | None = None,
) -> dict:
    """One run; ``sim_args`` are added to the sim's options (``vtol-bench --sim-arg``); with ``profile_dir`` both
    processes run under cProfile and leave their ``.prof`` there (:mod:`autopilot.wire.profiling`)."""
    sim_extra, autopilot_extra = SENSORS[sensors]
    with Run(prefer_idle_core=True, spin_us=spin_us) as run:
        inst = run.instance(
            speed=0.0,
            seed=1,
            rate_hz=rate_hz,
            pin=True,
            spin_us=spin_us,
            sim_args=["--duration", f"{duration_s:g}", *sim_extra, *sim_args],
            autopilot_args=["--script", SCRIPT, *autopilot_extra],
        )
        with profiled(profile_dir):
            inst.start()
        sim = inst.procs["sim"]
        wait_for(lambda: sim.poll() is not None, max(300.0, 10.0 * duration_s), "the lockstep run to end")
        inst.stop()
        summary = json_line(SIM_SUMMARY_RE, inst.logs["sim"], "sim summary")
        loop = json_line(LOOP_STATS_RE, inst.logs["autopilot"], "autopilot loop stats")
        wall = summary["served_wall_s"]
        if not wall or summary["sim_s"] < duration_s - 1e-6:
            raise BenchError(f"lockstep run incomplete: {summary}")
        return {
            "speedup": summary["sim_s"] / wall,
            "sim_s": summary["sim_s"],
            "wall_s": wall,
            "cores": run.cores,
            "spinning": inst.spinning,
            "resends": summary["resends"],
            "stale": summary["stale"],
            "sim_cpu_s": summary["cpu_s"],
            "autopilot_work_p50_us": loop["work_p50_us"],
            "autopilot_ticks": loop["ticks"],
            "gcs_packets": run.drain.packets,
            "gcs_bytes": run.drain.bytes,
            "max_alt_m": tlog_max_alt(inst.log_dir),
            "budget_us": {  # µs per tick in each part of each process's tick (vtol-bench's budget table)
                "autopilot": loop.get("budget_us", {}),
                "autopilot_tasks": loop.get("tasks_us", {}),
                "sim": summary.get("budget_us", {}),
            },
        }
