"""Runs a sweep on Dask distributed: an embedded ``LocalCluster`` of process workers, or an existing cluster.

Runs go out in chunks (a task flies a few runs), so the scheduler's cost per run stays small. Dask reschedules
the tasks of a worker that dies, and since a run's result depends on (seed, k) alone, a rerun gives the same row.
Results are written to ``results.parquet`` as they arrive (every ``FLUSH_S`` of wall time) and at the end, so an
interrupted sweep keeps what it flew and ``--resume`` flies only the runs missing from the folder.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from distributed import Client, LocalCluster, as_completed
from tqdm import tqdm

from . import outputs
from .flight import fly_chunk
from .spec import Spec

FLUSH_S = 5.0
TASKS_PER_WORKER = 8  # enough tasks that a worker never waits, few enough to keep the scheduler's share small
MAX_CHUNK = 32


@dataclass
class SweepRun:
    rows: list[dict]
    summary: dict
    flown: list[int]  # the runs flown by this call (with --resume, those that were missing)


def chunks(runs: list[int], workers: int) -> list[list[int]]:
    size = max(1, min(MAX_CHUNK, len(runs) // max(1, workers * TASKS_PER_WORKER)))
    return [runs[i : i + size] for i in range(0, len(runs), size)]


def default_workers() -> int:
    return len(os.sched_getaffinity(0))


def _progress(total: int, initial: int, enabled: bool) -> tqdm | None:
    """tqdm's bar on stderr: runs done of the sweep's total, counting those a resume found done."""
    return tqdm(total=total, initial=initial, unit="run", file=sys.stderr, dynamic_ncols=True) if enabled else None


def open_client(workers: int | None, scheduler: str | None) -> tuple[Client, LocalCluster | None]:
    """A client of ``scheduler``, or of a new LocalCluster with ``workers`` single-threaded process workers."""
    if scheduler:
        return Client(scheduler, timeout=20), None
    cluster = LocalCluster(
        n_workers=workers or default_workers(),
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",  # loopback: the embedded cluster serves nobody else
        # No dashboard (nobody looks at it); the HTTP server the scheduler always starts (its health routes) on a free
        # port rather than 8787, which another cluster or a user's may hold.
        dashboard_address=":0",
        scheduler_kwargs={"dashboard": False},
        scheduler_port=0,
        silence_logs=50,
    )
    return Client(cluster), cluster


def run_sweep(
    spec: Spec,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
    client: Client | None = None,
    on_result: Callable[[int], None] | None = None,
) -> SweepRun:
    """Fly every run of ``spec`` missing from ``out`` (all of them without ``resume``) and write the outputs.
    ``on_result(runs flown so far)`` is called as results arrive."""
    out.mkdir(parents=True, exist_ok=True)
    rows = outputs.read_results(out, spec) if resume else []
    done = {r["run"] for r in rows}
    todo = [k for k in range(spec.total_runs) if k not in done]
    own = client is None
    cluster = None
    if own:
        client, cluster = open_client(workers, scheduler)
    assert client is not None
    try:
        n_workers = len(client.scheduler_info().get("workers", {})) or (workers or 0)
        bar = _progress(spec.total_runs, len(done), progress)
        t0 = time.monotonic()
        last_flush = t0
        tasks = [client.submit(fly_chunk, spec, c, pure=False) for c in chunks(todo, max(1, n_workers))]
        for fut in as_completed(tasks):
            got = fut.result()
            rows.extend(got)
            if bar is not None:
                bar.update(len(got))
            if on_result is not None:
                on_result(len(rows) - len(done))
            now = time.monotonic()
            if now - last_flush >= FLUSH_S:
                outputs.write_results(out, spec, rows)
                last_flush = now
        wall = time.monotonic() - t0
        if bar is not None:
            bar.close()
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    outputs.write_results(out, spec, rows)
    summary = outputs.summarise(spec, sorted(rows, key=lambda r: r["run"]), wall, n_workers, todo)
    outputs.write_summary(out, summary)
    return SweepRun(rows, summary, todo)
