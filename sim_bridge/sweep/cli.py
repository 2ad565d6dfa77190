"""``vtol-sweep SPEC.toml --out DIR``: Monte-Carlo and grid studies of seeded flights on Dask distributed.

Without ``--scheduler`` it starts an embedded ``distributed.LocalCluster`` (process workers, one per core unless
``--workers``); with ``--scheduler tcp://HOST:8786`` it submits to a cluster started with ``dask scheduler`` and
``dask worker``. A progress bar on stderr while it runs, one summary line at the end (``--json``: one JSON
object). ``--bench`` measures runs per second with 1 and 2 workers and one worker's real-time factor.

Exit codes: 0 the sweep completed (whatever its pass rate), 1 it could not run (no scheduler, a worker error
outside the runs), 2 a bad spec or option, refused before any run starts.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .spec import SpecError, load

PROG = "vtol-sweep"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description="Monte-Carlo and grid sweeps of seeded vtol-sitl flights.")
    ap.add_argument("spec", nargs="?", type=Path, metavar="SPEC.toml", help="the sweep's spec")
    ap.add_argument("--out", type=Path, default=None, help="output folder (results.parquet, summary.json, PNGs)")
    ap.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: one per core)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler, tcp://HOST:PORT")
    ap.add_argument("--resume", action="store_true", help="fly only the runs missing from --out")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the summary line")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNGs")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--bench", action="store_true", help="measure runs/s with 1 and 2 workers and the real-time factor")
    ap.add_argument("--bench-runs", type=int, default=200, help="--bench: runs per measurement (default 200)")
    return ap


def _fail(text: str, code: int) -> int:
    print(f"{PROG}: {text}", file=sys.stderr)
    return code


def _line(s: dict, out: Path) -> str:
    rate = f"{s['runs_per_s']:.1f} runs/s" if s["runs_per_s"] else "nothing to fly"
    return (
        f"{PROG}: {s['runs']} runs ({s['flown_now']} flown now), {s['passed']} passed, {s['failed']} failed, "
        f"{s['errored']} errored in {s['wall_s']:.1f} s on {s['workers']} workers ({rate}) -> {out}"
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.bench:
        from .bench import run_bench

        result = run_bench(args.bench_runs)
        print(json.dumps(result) if args.json else result["text"])
        return 0
    if args.spec is None or args.out is None:
        return _fail("give SPEC.toml and --out DIR (or --bench)", 2)
    if args.workers is not None and args.workers < 1:
        return _fail(f"--workers {args.workers}: must be >= 1", 2)
    if args.workers is not None and args.scheduler:
        return _fail("--workers is for the embedded cluster: the cluster at --scheduler has its own", 2)
    try:
        spec = load(args.spec)
    except SpecError as exc:
        return _fail(f"{args.spec}: {exc}", 2)
    from . import runner  # dask is imported only once the spec is good

    try:
        result = runner.run_sweep(
            spec, args.out, args.workers, args.scheduler, args.resume, progress=not (args.no_progress or args.json)
        )
    except ValueError as exc:
        return _fail(str(exc), 2)
    except OSError as exc:
        return _fail(f"cannot run the sweep: {exc}", 1)
    summary = result.summary
    if not args.no_plots:
        from .plots import plot_all

        summary["plots"] = [str(p) for p in plot_all(spec, result.rows, args.out)]
    summary["out"] = str(args.out)
    print(json.dumps(summary) if args.json else _line(summary, args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
