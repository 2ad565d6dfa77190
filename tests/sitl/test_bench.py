"""``vtol-bench --quick --json`` runs and reports every figure with a sane type. A benchmark is not a timed
test: no speed is asserted here (the machine is shared)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from sim_bridge.tools.bench.report import table

# It starts real sim and autopilot processes (lockstep and realtime) and a ping-pong pair.
pytestmark = pytest.mark.sitl


def bench_cmd() -> list[str]:
    script = Path(sys.executable).parent / "vtol-bench"
    return [str(script)] if script.exists() else [sys.executable, "-m", "sim_bridge.tools.bench"]


def positive(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def count(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """One ``--quick --json`` run, with ``--profile``'s extra lockstep run after the measured ones (one bench's
    fixed costs, the ping-pong and realtime runs, for both the figures and the profiles)."""
    prof = tmp_path_factory.mktemp("bench") / "prof"
    cmd = bench_cmd() + ["--quick", "--json", "--profile", str(prof)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, proc.stdout  # one JSON object, nothing else on stdout
    return json.loads(lines[0])


def test_lockstep_and_ceiling(report):
    for key in (
        "lockstep_speedup",
        "ceiling_speedup",
        "ceiling_steps_per_s",
        "lockstep_over_ceiling",
        "ceiling_fast_speedup",
        "core_step_us",
        "core_step_p99_us",
    ):
        assert positive(report[key]), key
    assert report["lockstep_over_ceiling"] == pytest.approx(report["lockstep_speedup"] / report["ceiling_speedup"])
    assert report["ceiling_speedup"] == pytest.approx(report["ceiling_steps_per_s"] / 100.0)
    assert len(report["lockstep_runs"]) == 1 and all(positive(x) for x in report["lockstep_runs"])
    # Run by run: each lockstep run over the ceiling run measured beside it (one pair in --quick).
    (ceil,) = report["ceiling_runs"]
    assert positive(ceil) and report["ceiling_speedup"] == pytest.approx(ceil)
    assert report["paired_over_ceiling_runs"] == [pytest.approx(report["lockstep_runs"][0] / ceil)]
    assert report["paired_over_ceiling"] == pytest.approx(report["lockstep_over_ceiling"])  # one pair: the same
    assert all(math.isnan(x) for x in report["paired_over_ceiling_ci95"])  # no interval from one pair
    lk = report["lockstep"]
    assert lk["rate_hz"] == 100.0 and lk["script"] == "arm@2,takeoff:10@3,land@40"
    (run,) = lk["runs"]
    assert run["sim_s"] == pytest.approx(lk["sim_s"])
    assert count(run["resends"]) and count(run["stale"]) and count(run["gcs_packets"])
    assert run["gcs_packets"] > 0  # the GCS sink really received the telemetry
    assert run["autopilot_ticks"] >= int(lk["sim_s"] * 100) - 1
    assert run["max_alt_m"] is not None and run["max_alt_m"] > 1.0  # a real take-off happened (10 s: climbing)
    # With two or more cores the pair runs as vtol-sitl --speed 0 runs it: a core each, busy-waiting; the
    # one-core figures are reported beside it.
    assert run["spinning"] == (report["cpus"] > 1) and (lk["spin_us"] > 0) == (report["cpus"] > 1)
    assert run["cores"]["sim"] != run["cores"]["autopilot"] if run["spinning"] else True
    one = report["one_core"]
    if report["cpus"] > 1:
        for key in ("lockstep_speedup", "ceiling_speedup", "lockstep_over_ceiling", "ceiling_fast_speedup"):
            assert positive(one[key]), key
        (run1,) = one["runs"]
        assert not run1["spinning"] and run1["cores"]["sim"] == run1["cores"]["autopilot"]
        assert run1["max_alt_m"] > 1.0
    else:
        assert one is None


@pytest.mark.parametrize("rate", ["100", "400"])
def test_realtime(report, rate):
    rt = report["realtime"][rate]
    assert rt["rate_hz"] == float(rate)
    assert positive(rt["duration_s"])
    for key in ("ticks", "missed", "overruns"):
        assert count(rt[key]), key
    assert rt["ticks"] > 0
    for key in (
        "lateness_p50_us",
        "lateness_p99_us",
        "lateness_max_us",
        "work_p50_us",
        "cpu_autopilot_pct",
        "cpu_sim_pct",
    ):
        assert isinstance(rt[key], float) and math.isfinite(rt[key]) and rt[key] >= 0.0, key
    assert rt["lateness_p50_us"] <= rt["lateness_p99_us"] <= rt["lateness_max_us"]
    b = rt["baseline"]  # the empty loop beside it: the machine's own floor
    assert b["ticks"] > 0 and 0.0 <= b["lateness_p50_us"] <= b["lateness_p99_us"] <= b["lateness_max_us"]
    assert math.isfinite(b["cpu_pct"]) and b["cpu_pct"] >= 0.0


def test_stall_probe(report):
    st = report["stalls"]
    assert st["duration_s"] == 0.5 and len(st["cpus"]) == report["cpus"]
    for c in st["cpus"].values():
        assert c["stalls_over_1ms_per_s"] >= 0.0 and 0.0 <= c["stalled_pct"] < 100.0
        assert (c["longest_ms"] > 1.0) == (c["stalls_over_1ms_per_s"] > 0.0)
    assert st["steal_pct"] is None or st["steal_pct"] >= 0.0


def test_context(report):
    assert count(report["cpus"]) and report["cpus"] >= 1
    assert len(report["loadavg_start"]) == 3 and len(report["loadavg_end"]) == 3
    assert report["quick"] is True


def test_bad_arguments_and_help():
    proc = subprocess.run(bench_cmd() + ["--runs", "0"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--runs" in proc.stderr
    proc = subprocess.run(bench_cmd() + ["--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "--quick" in proc.stdout and "--json" in proc.stdout


def test_per_tick_budget(report):
    """Each process's parts of a lockstep tick, in µs per tick: every part was timed, and the parts with the
    waiting add up to the tick the run measured (the sim's from its served time; the autopilot's from its first tick
    to its last, within the sim's served span)."""
    (run,) = report["lockstep"]["runs"]
    budget = run["budget_us"]
    tick_us = 1e6 / (report["lockstep"]["rate_hz"] * run["speedup"])
    sim, ap, tasks = budget["sim"], budget["autopilot"], budget["autopilot_tasks"]
    assert set(sim) == {"plant", "sensors", "link_out", "link_in", "wait"}
    assert {"sim_in", "core", "sim_out", "tlog", "tasks", "tick_other", "wait"} <= set(ap)
    for part in ("plant", "sensors", "link_out", "link_in"):
        assert positive(sim[part]), part
    for part in ("sim_in", "core", "sim_out", "tlog", "tasks"):
        assert positive(ap[part]), part
    assert sum(sim.values()) == pytest.approx(tick_us, rel=0.02)
    # The autopilot's parts may exceed the tick by its one-time work too (the first tick's cold paths: about a
    # millisecond, which a --quick run's 600 ticks of 20 us on a fast minute spread to 1.7 us a tick): 2 ms of the run
    # beside the 5 %. A part counted twice is several us a tick beyond both.
    slack_us = 2000.0 / run["autopilot_ticks"]
    assert sum(ap.values()) <= tick_us * 1.05 + slack_us
    assert (
        positive(tasks["telemetry"])
        and sum(v for k, v in tasks.items() if not k.startswith("wall:")) <= ap["tasks"] * 1.05
    )  # the vehicle-clock tasks are what the tick's "tasks" part spent
    assert report["budget_us"]["sim"]["plant"] == pytest.approx(sim["plant"])  # one run: its median is itself


def test_profile_writes_both_processes_profiles(report):
    out = Path(report["profile_dir"])
    names = sorted(p.name.split("-")[0] for p in out.glob("*.prof"))
    assert names == ["autopilot", "sim"], names  # the profiled lockstep run's pair, nothing else
    text = table(report)  # what vtol-bench prints without --json
    assert "per-tick budget" in text and "profile (cProfile" in text
    assert "  autopilot-" in text and "  sim-" in text  # each process's functions listed
