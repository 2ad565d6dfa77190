"""A sweep through ``--scheduler`` on a real cluster (issue 14, must-show 2): ``dask scheduler`` and two
``dask worker`` processes on loopback, one worker killed mid-sweep; Dask reschedules its runs and every run
completes, with the rows an in-process flight of the same run gives."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib

import pytest
from distributed import Client

from sim_bridge.sweep.flight import fly_run
from sim_bridge.sweep.runner import run_sweep
from sim_bridge.sweep.spec import parse

pytestmark = pytest.mark.closed_loop

SPEC = """
[sweep]
scenario = "takeoff"
runs = 240
seed = 11
[scenario]
alt_m = 3.0
hold_s = 1.0
[vary]
"sim.mass" = { uniform = [2.3, 2.7] }
"param.ALT_KP" = { uniform = [0.4, 0.6] }
"""
START_S = 60.0


def dask(*args: str, log) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    cmd = [sys.executable, "-m", "dask", *args]
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@pytest.fixture
def cluster(tmp_path):
    """(scheduler address, the two worker processes) of a loopback cluster started with Dask's own commands."""
    sched_file = tmp_path / "scheduler.json"
    logs = [open(tmp_path / f"{name}.log", "w") for name in ("scheduler", "worker-a", "worker-b")]
    procs = [dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                  "--scheduler-file", str(sched_file), log=logs[0])]  # fmt: skip
    deadline = time.monotonic() + START_S
    while not sched_file.exists() and time.monotonic() < deadline:
        assert procs[0].poll() is None, (tmp_path / "scheduler.log").read_text()
        time.sleep(0.1)
    address = json.loads(sched_file.read_text())["address"]
    for name, log in zip(("a", "b"), logs[1:]):
        procs.append(dask("worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                          "--name", name, "--host", "127.0.0.1", log=log))  # fmt: skip
    with Client(address, timeout=START_S) as client:
        client.wait_for_workers(2, timeout=START_S)
    yield address, procs[1:], tmp_path
    for p in reversed(procs):
        stop(p)
    for log in logs:
        log.close()


def test_a_killed_worker_loses_no_run(cluster):
    address, (worker_a, worker_b), tmp_path = cluster
    spec = parse(tomllib.loads(SPEC))
    killed_at = []

    def kill_b(flown: int) -> None:
        if not killed_at and flown >= spec.total_runs // 4:
            worker_b.send_signal(signal.SIGKILL)
            killed_at.append(flown)

    res = run_sweep(spec, tmp_path / "out", scheduler=address, progress=False, on_result=kill_b)
    assert killed_at and killed_at[0] < spec.total_runs  # it died mid-sweep
    assert worker_b.wait(10) == -signal.SIGKILL and worker_a.poll() is None
    assert res.summary["workers"] == 2
    rows = sorted(res.rows, key=lambda r: r["run"])
    assert [r["run"] for r in rows] == list(range(spec.total_runs))
    assert res.summary["errored"] == 0 and all(r["error"] == "" for r in rows)
    with Client(address, timeout=START_S) as client:
        assert len(client.scheduler_info()["workers"]) == 1
    for k in (0, 97, spec.total_runs - 1):  # the cluster's rows are the in-process flight's
        assert {m: v for m, v in fly_run(spec, k).items()} == rows[k]
