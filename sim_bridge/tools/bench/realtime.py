"""The realtime figures: the autopilot's tick lateness and missed ticks, and each process's CPU share, over a
measured window of a ``--realtime`` pair; beside them the empty loop's (``--baseline-loop``, a child process)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

from .harness import LOOP_STATS_RE, BenchError, Run, json_line, wait_for
from .machine import proc_cpu_s


def run_realtime(rate_hz: float, duration_s: float) -> dict:
    settle_s = 0.5
    with Run() as run:
        inst = run.instance(
            realtime=True, seed=1, rate_hz=rate_hz, autopilot_args=["--run-for", f"{duration_s + 2 * settle_s:g}"]
        )
        inst.start(("sim",))
        inst.start(("autopilot",))
        ap, sim = inst.procs["autopilot"], inst.procs["sim"]
        wait_for(
            lambda: "vtol-autopilot: sysid" in inst.logs["autopilot"].read_text(errors="replace"),
            60.0,
            "the autopilot to start",
            inst,
        )
        time.sleep(settle_s)
        w0, a0, s0 = time.monotonic(), proc_cpu_s(ap.pid), proc_cpu_s(sim.pid)
        time.sleep(duration_s)
        w1, a1, s1 = time.monotonic(), proc_cpu_s(ap.pid), proc_cpu_s(sim.pid)
        wait_for(lambda: ap.poll() is not None, 30.0 + duration_s, "the autopilot's --run-for to end")
        loop = json_line(LOOP_STATS_RE, inst.logs["autopilot"], "autopilot loop stats")
        if None in (a0, a1, s0, s1):
            raise BenchError("a realtime process ended inside the measured window")
        wall = w1 - w0
        return {
            "rate_hz": rate_hz,
            "duration_s": wall,
            "ticks": loop["ticks"],
            "missed": loop["missed"],
            "overruns": loop["overruns"],
            "lateness_p50_us": loop["lateness_p50_us"],
            "lateness_p99_us": loop["lateness_p99_us"],
            "lateness_max_us": loop["lateness_max_us"],
            "work_p50_us": loop["work_p50_us"],
            "cpu_autopilot_pct": 100.0 * (a1 - a0) / wall,
            "cpu_sim_pct": 100.0 * (s1 - s0) / wall,
            "gcs_packets": run.drain.packets,
        }


def run_baseline(rate_hz: float, duration_s: float) -> dict:
    me = [
        sys.executable,
        "-m",
        "sim_bridge.tools.bench",
        "--baseline-loop",
        f"{rate_hz:g}",
        "--realtime-s",
        f"{duration_s:g}",
    ]
    out = subprocess.run(me, capture_output=True, text=True, timeout=60.0 + 2 * duration_s, stdin=subprocess.DEVNULL)
    if out.returncode != 0:
        raise BenchError(f"baseline loop failed: {out.stderr[-500:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])
