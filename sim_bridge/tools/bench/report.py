"""All measurements in one run (:func:`measure`, the ``--json`` object) and the table printed without ``--json``."""

from __future__ import annotations

import argparse
import math
import os
import statistics
from pathlib import Path

from autopilot import COMPILED_MODULES
from sim_bridge.sitl.launcher import spin_us_for

from .budget import budget_lines, median_budget, profile_lines
from .core_step import core_step
from .lockstep import SCRIPT, run_lockstep
from .machine import stall_probe
from .pingpong import run_pingpong
from .realtime import run_baseline, run_realtime


def figures(r: dict) -> dict:
    """The headline figures of one mode's runs: medians, each run, and each lockstep run over its own ceiling."""
    lock_speed = statistics.median(x["speedup"] for x in r["lock"])
    ceil_speed = statistics.median(x["speedup"] for x in r["ceil"])
    pairs = [lk["speedup"] / c["speedup"] for lk, c in zip(r["lock"], r["ceil"], strict=True) if c["speedup"] > 0]
    return {
        "lockstep_speedup": lock_speed,
        "lockstep_runs": [x["speedup"] for x in r["lock"]],
        "ceiling_speedup": ceil_speed,
        "ceiling_runs": [x["speedup"] for x in r["ceil"]],
        "ceiling_steps_per_s": statistics.median(x["steps_per_s"] for x in r["ceil"]),
        "lockstep_over_ceiling": lock_speed / ceil_speed if ceil_speed > 0 else 0.0,
        "paired_over_ceiling": statistics.median(pairs) if pairs else 0.0,
        "paired_over_ceiling_runs": pairs,
        "paired_over_ceiling_ci95": list(median_ci(pairs)),
        "ceiling_fast_speedup": statistics.median(x["speedup"] for x in r["fast"]),
    }


def measure(args: argparse.Namespace) -> dict:
    quick, load0 = args.quick, os.getloadavg()
    runs = args.runs if args.runs is not None else (1 if quick else 3)
    lock_s = args.lockstep_s if args.lockstep_s is not None else (6.0 if quick else 60.0)
    rt_s = args.realtime_s if args.realtime_s is not None else (1.0 if quick else 20.0)
    pp_steps = 1000 if quick else 20000
    spin = spin_us_for(0.0, 1) if len(os.sched_getaffinity(0)) > 1 else 0  # as vtol-sitl --speed 0 runs one instance
    modes = {"default": spin, "one_core": 0} if spin else {"default": 0}
    res, compared = _lockstep_runs(args, modes, runs, lock_s, pp_steps)

    main_fig = figures(res["default"])
    lock = res["default"]["lock"]
    profile = getattr(args, "profile", None)
    if profile:
        folder = Path(profile).resolve()
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.glob("*.prof"):
            old.unlink()
        run_lockstep(lock_s, spin_us=spin, sensors=getattr(args, "sensors", "default"),
                     sim_args=tuple(getattr(args, "sim_arg", None) or ()), profile_dir=folder)  # fmt: skip
    realtime = _realtime_runs(getattr(args, "realtime_runs", 1) or 1, rt_s)
    stalls = stall_probe(0.5 if quick else 3.0)
    core = core_step(500 if quick else 5000)
    return {
        **main_fig,
        "lockstep": {
            "sim_s": lock_s,
            "rate_hz": 100.0,
            "script": SCRIPT,
            "spin_us": spin,
            "runs": lock,
            "sensors": getattr(args, "sensors", "default"),
            "sim_args": list(getattr(args, "sim_arg", None) or []),
        },  # fmt: skip
        "budget_us": median_budget(lock),
        "profile_dir": str(Path(profile).resolve()) if profile else None,
        "compare": _compare(args, [x["speedup"] for x in lock], compared),
        "one_core": figures(res["one_core"]) | {"runs": res["one_core"]["lock"]} if "one_core" in res else None,
        "realtime": realtime,
        "stalls": stalls,
        "core_step_us": core["median_us"],
        "core_step_p99_us": core["p99_us"],
        "cpus": len(os.sched_getaffinity(0)),
        "compiled": list(COMPILED_MODULES),  # the modules that run compiled (autopilot.native)
        "loadavg_start": list(load0),
        "loadavg_end": list(os.getloadavg()),
        "quick": quick,
    }


def _lockstep_runs(args: argparse.Namespace, modes: dict, runs: int, lock_s: float, pp_steps: int):
    """({mode: {"lock", "ceil", "fast": [runs]}}, [the --compare-sim-arg runs]). Each lockstep run sits next to its
    ceilings, on the same cores, so they see the same load; a compared run sits beside each default-mode run."""
    res: dict = {m: {"lock": [], "ceil": [], "fast": []} for m in modes}
    compared: list = []
    sensors = getattr(args, "sensors", "default")
    sim_args = tuple(getattr(args, "sim_arg", None) or ())
    compare = tuple(getattr(args, "compare_sim_arg", None) or ())
    for i in range(runs):
        for mode, spin_us in modes.items():
            r = res[mode]
            pair = [(r["lock"], sim_args)]
            if compare and mode == "default":
                # ABBA: the compared run goes second, then first, so a drift in the machine's load cancels out
                pair.insert(1 if i % 2 == 0 else 0, (compared, sim_args + compare))
            for out, options in pair:
                out.append(run_lockstep(lock_s, spin_us=spin_us, sensors=sensors, sim_args=options))
            cores = r["lock"][-1]["cores"]
            r["ceil"].append(run_pingpong(pp_steps, cores, spin_us=spin_us))
            r["fast"].append(run_pingpong(pp_steps, cores, fast=True, spin_us=spin_us))
    return res, compared


def _realtime_runs(runs: int, rt_s: float) -> dict:
    """Each rate's realtime run and its empty loop, ``runs`` times, the rates in turn (ABBA: the empty loop first
    on every other pass, so a drift in the machine's timer cancels out). A rate's entry is its first pair's figures
    (the vehicle's, its floor as ``baseline``), the p99 over the floor of every pair, their median and its 95 %
    interval: the lateness tail of a 20-s run on a VM moves by half from one run to the next."""
    pairs: dict[str, list[dict]] = {"100": [], "400": []}
    for i in range(runs):
        for rate in (100.0, 400.0):
            if i % 2 == 0:
                r = run_realtime(rate, rt_s)
                r["baseline"] = run_baseline(rate, rt_s)
            else:
                b = run_baseline(rate, rt_s)
                r = run_realtime(rate, rt_s) | {"baseline": b}
            pairs[f"{rate:g}"].append(r)
    out = {}
    for rate, rs in pairs.items():
        ratios = [
            r["lateness_p99_us"] / r["baseline"]["lateness_p99_us"] for r in rs if r["baseline"]["lateness_p99_us"] > 0
        ]
        out[rate] = rs[0] | {
            "p99_over_floor": statistics.median(ratios) if ratios else math.nan,
            "p99_over_floor_runs": ratios,
            "p99_over_floor_ci95": list(median_ci(ratios)),
            "cpu_autopilot_pct_runs": [r["cpu_autopilot_pct"] for r in rs],
            "runs": rs[1:],
        }
    return out


def median_ci(values: list[float], level: float = 0.95) -> tuple[float, float]:
    """A distribution-free confidence interval for the median of ``values``: the order statistics x_(j) and
    x_(n+1-j), j the largest rank with 2·P(B < j) <= 1 - level for B ~ Binomial(n, 1/2), so the interval covers the
    median with at least ``level``. (nan, nan) when no j qualifies (fewer than six values at 95 %)."""
    xs, n = sorted(values), len(values)
    below, j = 0.0, 0  # P(B < j + 1), j qualified so far
    for rank in range(1, n + 1):
        below += math.comb(n, rank - 1) / 2.0**n  # P(B < rank)
        if 2.0 * below > 1.0 - level:
            break
        j = rank
    return (xs[j - 1], xs[n - j]) if j else (math.nan, math.nan)


def _compare(args: argparse.Namespace, main_runs: list[float], compared: list) -> dict | None:
    """The --compare-sim-arg runs: their median speedup, and the main runs' against them. The ratio is the median of
    each main run over the compared run beside it (ABBA: run back to back, they share the machine's moment). On a
    shared host the speed drifts over seconds, and a ratio of the two medians moves with the drift more than the
    pairs do (docs/performance.md). ``ratio_of_medians`` is kept beside it."""
    if not compared:
        return None
    other = statistics.median(x["speedup"] for x in compared)
    pairs = [a / b["speedup"] for a, b in zip(main_runs, compared, strict=False) if b["speedup"] > 0]
    return {
        "sim_args": list(getattr(args, "sim_arg", None) or []) + list(args.compare_sim_arg),
        "lockstep_speedup": other,
        "lockstep_runs": [x["speedup"] for x in compared],
        "runs": compared,
        "pair_ratios": pairs,
        "speedup_ratio": statistics.median(pairs) if pairs else 0.0,  # main / compared: 0.87 = 13 % slower
        "speedup_ratio_ci95": list(median_ci(pairs)),  # where the pairs' median lies, at 95 % (the host's noise)
        "ratio_of_medians": statistics.median(main_runs) / other if other > 0 and main_runs else 0.0,
    }


def _lockstep_lines(r: dict) -> list[str]:
    lk = r["lockstep"]
    lines = [f"lockstep 100 Hz, {lk['sim_s']:g} s sim, telemetry + tlog, script {lk['script']}"]
    blocks = [(r, "sim and autopilot on a core each, busy-waiting" if lk["spin_us"] else "pair pinned to one core")]
    if r.get("one_core"):
        blocks.append((r["one_core"], "pair pinned to one core, sleeping in poll() (--no-spin)"))
    for fig, how in blocks:
        lines.append(f" {how}:")
        lines.append(
            f"  speedup (median)        {fig['lockstep_speedup']:8.1f} x   runs: "
            + ", ".join(f"{x:.1f}" for x in fig["lockstep_runs"])
        )
        run0 = (lk["runs"] if fig is r else fig["runs"])[0]
        lines.append(
            f"  autopilot work p50      {run0['autopilot_work_p50_us']:8.0f} us/frame, max alt "
            f"{run0['max_alt_m'] if run0['max_alt_m'] is not None else float('nan'):.2f} m, "
            f"resends {run0['resends']}, GCS packets {run0['gcs_packets']}"
        )
        lines.append(
            f"  ceiling (ping-pong)     {fig['ceiling_speedup']:8.1f} x   ({fig['ceiling_steps_per_s']:.0f} steps/s, "
            "pymavlink both sides)"
        )
        lines.append(
            f"  ping-pong, own framer   {fig['ceiling_fast_speedup']:8.1f} x   (SimCodec / SimLink, as the SITL runs)"
        )
        lines.append(f"  lockstep / ceiling      {fig['lockstep_over_ceiling']:8.2f}")
        lo, hi = fig["paired_over_ceiling_ci95"]
        lines.append(
            f"  the same, run by run    {fig['paired_over_ceiling']:8.2f}     (median of each run over its own "
            f"ceiling; 95 % interval {lo:.2f}-{hi:.2f})"
        )
    lines += budget_lines(r.get("budget_us", {}), 1e6 / (lk["rate_hz"] * r["lockstep_speedup"]))
    if r.get("profile_dir"):
        lines += profile_lines(Path(r["profile_dir"]))
    cmp = r.get("compare")
    if cmp:
        lines.append(
            f" with {' '.join(cmp['sim_args'])}: speedup (median) {cmp['lockstep_speedup']:.1f} x   runs: "
            + ", ".join(f"{x:.1f}" for x in cmp["lockstep_runs"])
            + f"; speedup above / this {cmp['speedup_ratio']:.3f} (median of the back-to-back pairs, 95 % interval "
            + "{:.3f}–{:.3f}; of the medians {:.3f})".format(*cmp["speedup_ratio_ci95"], cmp["ratio_of_medians"])
        )
    return lines


def _realtime_lines(r: dict) -> list[str]:
    lines = [
        f"realtime {'rate':>6} {'p50 us':>8} {'p99 us':>8} {'max us':>8} {'missed':>7} {'ticks':>7} "
        f"{'AP cpu%':>8} {'sim cpu%':>9}"
    ]
    for rt in r["realtime"].values():
        lines.append(
            f"         {rt['rate_hz']:>6g} {rt['lateness_p50_us']:>8.0f} {rt['lateness_p99_us']:>8.0f} "
            f"{rt['lateness_max_us']:>8.0f} {rt['missed']:>7} {rt['ticks']:>7} {rt['cpu_autopilot_pct']:>8.1f} "
            f"{rt['cpu_sim_pct']:>9.1f}"
        )
        b = rt["baseline"]
        lines.append(
            f"   empty  {rt['rate_hz']:>6g} {b['lateness_p50_us']:>8.0f} {b['lateness_p99_us']:>8.0f} "
            f"{b['lateness_max_us']:>8.0f} {'':>7} {b['ticks']:>7} {b['cpu_pct']:>8.1f}   (a sleeping loop "
            "with no work: the machine's own floor)"
        )
        ratios = rt["p99_over_floor_runs"]
        lines.append(
            f"   p99 over the floor {rt['p99_over_floor']:.2f}"
            + (
                " (median of {} pairs: {}; 95 % interval {:.2f}–{:.2f})".format(
                    len(ratios), ", ".join(f"{x:.2f}" for x in ratios), *rt["p99_over_floor_ci95"]
                )
                if len(ratios) > 1
                else ""
            )  # fmt: skip
        )
    return lines


def _stall_lines(r: dict) -> list[str]:
    st = r["stalls"]
    lines = [
        f"vCPU stalls (a busy loop that never sleeps, {st['duration_s']:g} s per CPU; steal "
        + (f"{st['steal_pct']:.1f} %" if st["steal_pct"] is not None else "n/a")
        + "):"
    ]
    for cpu, c in st["cpus"].items():
        lines.append(
            f"  cpu {cpu}: {c['stalls_over_1ms_per_s']:6.1f} gaps > 1 ms per s, {c['stalled_pct']:5.1f} % of the "
            f"time, longest {c['longest_ms']:.1f} ms"
        )
    return lines


def table(r: dict) -> str:
    head = (
        f"vtol-bench ({'quick, ' if r['quick'] else ''}{r['cpus']} CPUs, load "
        f"{r['loadavg_start'][0]:.2f} -> {r['loadavg_end'][0]:.2f})"
    )
    core = f"core step (in-process)  {r['core_step_us']:8.1f} us median, {r['core_step_p99_us']:.1f} us p99"
    names = ", ".join(r.get("compiled") or []) or "none (the flight core runs as Python)"
    compiled = f"compiled modules        {names}"
    return "\n".join([head, "", *_lockstep_lines(r), "", *_realtime_lines(r), *_stall_lines(r), "", core, compiled])
