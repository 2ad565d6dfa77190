"""``vtol-bench``'s command line; hidden options run one side of a ping-pong or the empty loop as a child process.
Exit codes: 0, 1 when a measurement fails, 2 for a bad option."""

from __future__ import annotations

import argparse
import json
import sys

from .harness import BenchError
from .machine import baseline_loop
from .pingpong import pingpong_autopilot, pingpong_sim
from .report import measure, table


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="vtol-bench", description="Benchmark the vtol-sitl lockstep speed and realtime loop."
    )
    ap.add_argument("--quick", action="store_true", help="short runs (6 s lockstep, 1 s realtime, one run)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ap.add_argument("--runs", type=int, default=None, help="lockstep runs, the median is reported (default 3, quick 1)")
    ap.add_argument("--lockstep-s", type=float, default=None, help="sim seconds per lockstep run (default 60)")
    ap.add_argument(
        "--realtime-s", type=float, default=None, help="measured wall seconds per realtime rate (default 20)"
    )
    ap.add_argument(
        "--realtime-runs",
        type=int,
        default=1,
        metavar="N",
        help="realtime runs per rate, each beside its own empty loop; the median p99 over the floor and its 95 %% "
        "interval are reported (default 1)",
    )
    ap.add_argument(
        "--sensors",
        choices=("default", "baro", "all"),
        default="default",
        help="lockstep runs with the sim's default sensors, the barometer alone, or all of them with GPS altitude "
        "and the rangefinder fused (default: default)",
    )
    ap.add_argument(
        "--sim-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="an option for every lockstep run's vtol-sim (repeat it; --sim-arg=--no-imu for a value starting --)",
    )
    ap.add_argument(
        "--compare-sim-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="run each lockstep run again, interleaved, with these vtol-sim options added (repeat it), and report "
        "both (e.g. --compare-sim-arg=--no-imu: the IMU's cost)",
    )
    ap.add_argument(
        "--profile",
        nargs="?",
        const="vtol-bench-profile",
        default=None,
        metavar="DIR",
        help="one more lockstep run with both processes under cProfile: their .prof files in DIR (default "
        "vtol-bench-profile) and the functions that take the most time in the table",
    )
    ap.add_argument("--pingpong-sim", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--pingpong-warmup", type=int, default=500, help=argparse.SUPPRESS)
    ap.add_argument("--pingpong-autopilot", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--pingpong-fast", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--pingpong-spin-us", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--baseline-loop", type=float, default=None, help=argparse.SUPPRESS)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.pingpong_sim is not None:
        pingpong_sim(args.pingpong_sim, args.pingpong_warmup, args.pingpong_fast, args.pingpong_spin_us)
        return 0
    if args.baseline_loop is not None:
        baseline_loop(args.baseline_loop, args.realtime_s or 20.0)
        return 0
    if args.pingpong_autopilot is not None:
        pingpong_autopilot(args.pingpong_autopilot, args.pingpong_fast, args.pingpong_spin_us)
        return 0
    if args.runs is not None and args.runs < 1:
        print("vtol-bench: --runs must be >= 1", file=sys.stderr)
        return 2
    if args.realtime_runs < 1:
        print("vtol-bench: --realtime-runs must be >= 1", file=sys.stderr)
        return 2
    try:
        result = measure(args)
    except BenchError as exc:
        print(f"vtol-bench: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(result) if args.json else table(result), flush=True)
    return 0
