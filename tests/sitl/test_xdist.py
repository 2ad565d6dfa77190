"""The pytest plugin under pytest-xdist: ``python -m pytest -n 2`` runs the docs' example test
(docs/pytest-plugin.md) on two workers at once, each with vehicles of its own (instance claims: a lock file per
instance, its ports checked free)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from .test_docs_example import docs_example

pytestmark = pytest.mark.sitl

# Each flight records its worker, instance and sim port, then waits (its vehicle still up) until the other has
# recorded too: both vehicles are alive at once, so their instances must differ.
RECORD = """
import os
import time
from pathlib import Path


def _record(sitl, name, other):
    d = Path(os.environ["VTOL_XDIST_RECORD"])
    (d / name).write_text(f"{os.environ.get('PYTEST_XDIST_WORKER', 'none')} {sitl.instance} {sitl.proc.ports['sim']}")
    deadline = time.monotonic() + 120
    while not (d / other).exists():
        assert time.monotonic() < deadline, "the other worker never flew"
        time.sleep(0.05)
"""


def test_docs_example_under_xdist_two_workers(tmp_path):
    pytest.importorskip("xdist")
    work = tmp_path / "user-project"
    record = tmp_path / "record"
    work.mkdir()
    record.mkdir()
    example = docs_example()
    name = example.split("def ", 1)[1].split("(", 1)[0]
    body = RECORD
    for i in range(2):  # the example twice, so each worker flies one; each records who flew it where
        code = example.replace(f"def {name}(", f"def {name}_{i}(", 1)
        body += "\n\n" + code.rstrip() + f"\n    _record(sitl, 'flight-{i}', 'flight-{1 - i}')\n"
    (work / "test_example.py").write_text(body)
    repo = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "VTOL_XDIST_RECORD": str(record), "PYTHONPATH": repo}
    p = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "2", "test_example.py"],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=300,
        stdin=subprocess.DEVNULL,
        env=env,
    )
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-2000:]
    assert "2 passed" in p.stdout
    flights = [(record / f"flight-{i}").read_text().split() for i in range(2)]
    workers = {f[0] for f in flights}
    instances = {f[1] for f in flights}
    assert workers == {"gw0", "gw1"}, flights  # two xdist workers really flew
    # alive at the same time (see RECORD), each on its own instance and ports
    assert len(instances) == 2 and len({f[2] for f in flights}) == 2, flights
