"""A sweep's files: ``results.parquet`` (one row a run, written with pyarrow) and ``summary.json``.

Rows are sorted by run number, so the file does not depend on the order the runs finished in. The spec's
fingerprint rides in the parquet metadata: ``--resume`` refuses a folder swept with a different spec.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from sim_bridge.batch.flight_metrics import METRICS

from .spec import Spec

RESULTS, SUMMARY = "results.parquet", "summary.json"
FINGERPRINT_KEY = b"vtol_sweep_spec"


def fingerprint(spec: Spec) -> str:
    return hashlib.sha256(repr(spec).encode()).hexdigest()[:16]


def schema(spec: Spec) -> pa.Schema:
    cols = [pa.field("run", pa.int64()), pa.field("noise_seed", pa.int64())]
    cols += [pa.field(k, pa.float64()) for k in (*spec.fixed, *spec.input_keys)]
    cols += [pa.field(m, pa.bool_() if m == "landed_disarmed" else pa.float64()) for m in METRICS]
    cols += [
        pa.field("vehicle_s", pa.float64()),
        pa.field("passed", pa.bool_()),
        pa.field("error", pa.string()),
        pa.field("alt_trace_m", pa.list_(pa.float64())),
    ]
    return pa.schema(cols, metadata={FINGERPRINT_KEY: fingerprint(spec).encode()})


def write_results(out: Path, spec: Spec, rows: list[dict]) -> None:
    """All rows, sorted by run, atomically (a reader never sees half a file)."""
    sch = schema(spec)
    rows = sorted(rows, key=lambda r: r["run"])
    table = pa.Table.from_pylist([{f.name: r.get(f.name) for f in sch} for r in rows], schema=sch)
    tmp = out / (RESULTS + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, out / RESULTS)


def read_results(out: Path, spec: Spec) -> list[dict]:
    """The rows already in ``out`` (for ``--resume``); raises ValueError if they came from another spec."""
    path = out / RESULTS
    if not path.exists():
        return []
    table = pq.read_table(path)
    meta = table.schema.metadata or {}
    if meta.get(FINGERPRINT_KEY, b"").decode() != fingerprint(spec):
        raise ValueError(f"{path} was written by a different spec: use another --out, or no --resume")
    return table.to_pylist()


def percentiles(values: list[float]) -> dict | None:
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if not len(x):
        return None
    p50, p95, p99 = np.percentile(x, [50, 95, 99])
    return {"p50": float(p50), "p95": float(p95), "p99": float(p99), "max": float(np.max(x))}


def summarise(spec: Spec, rows: list[dict], wall_s: float, workers: int, flown: list[int]) -> dict:
    errored = sum(1 for r in rows if r["error"])
    passed = sum(1 for r in rows if r["passed"])
    ok_rows = [r for r in rows if not r["error"]]
    now = set(flown)
    vehicle_s = sum(r.get("vehicle_s") or 0.0 for r in rows if r["run"] in now)
    stats = {}
    for m in METRICS:
        if m == "landed_disarmed":
            continue
        p = percentiles([r.get(m) for r in ok_rows])
        if p is not None:
            stats[m] = p
    return {
        "runs": len(rows),
        "passed": passed,
        "failed": len(rows) - passed - errored,
        "errored": errored,
        "criteria": [str(c) for c in spec.criteria],
        # runs meeting each criterion on its own (an errored run meets none)
        "passed_by_criterion": {str(c): sum(1 for r in ok_rows if c.holds(r.get(c.metric))) for c in spec.criteria},
        "loop": spec.mode if spec.mode == "sitl" else "full" if spec.full_loop else "lean",
        "metrics": stats,
        "flown_now": len(flown),
        "wall_s": wall_s,
        "workers": workers,
        "runs_per_s": len(flown) / wall_s if wall_s > 0 else None,
        # vehicle seconds flown per wall second and worker, by this call's runs
        "realtime_factor_per_worker": vehicle_s / wall_s / workers if wall_s > 0 and workers else None,
    }


def write_summary(out: Path, summary: dict) -> None:
    (out / SUMMARY).write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
