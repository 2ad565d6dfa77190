"""SciPy's results remembered between processes (``autopilot.core.design`` with ``autopilot.shell.design_store``):
the same bits as SciPy, a damaged or foreign file never taken for an answer, and a vehicle that starts after another
designed its filters without importing SciPy."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from autopilot.core import design
from autopilot.shell.design_store import CACHE_ENV, DesignStore, default_folder, solver_id

pytestmark = pytest.mark.unit


@pytest.fixture
def store(tmp_path):
    s = DesignStore(tmp_path / "design", solver_id() or b"")
    design.use_store(s)
    design._REMEMBERED.expm.clear()
    yield s
    design.use_store(None)
    design._REMEMBERED.expm.clear()


def _matrices(seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.normal(size=(n, n)) * rng.uniform(0.01, 3.0) for n in (1, 2, 3, 4, 4)]


def test_expm_gives_scipys_bits_computed_from_memory_and_from_the_store(store):
    for m in _matrices(1):
        want = scipy.linalg.expm(m)
        first = design.expm(m)
        assert first.tobytes() == want.tobytes() and first.shape == m.shape
        again = design.expm(m)  # from the process's memory
        assert again.tobytes() == want.tobytes()
        again[0, 0] = 1e9  # a caller's copy: the remembered result is not changed by it
        assert design.expm(m).tobytes() == want.tobytes()
    design._REMEMBERED.expm.clear()
    files = sorted(store.folder.iterdir())
    assert len(files) == 5  # one file per question
    for m in _matrices(1):
        assert design.expm(m).tobytes() == scipy.linalg.expm(m).tobytes()  # from the files


def test_discretise_is_unchanged_by_the_store(store):
    from autopilot.core.design import discretise, linearise
    from autopilot.core.model import VehicleModel

    lin = linearise(VehicleModel())
    q = np.diag([0.1, 0.1])
    n = 2
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n], m[:n, n:], m[n:, n:] = -lin.A, q, lin.A.T
    e = scipy.linalg.expm(m * 0.01)
    for _ in range(2):
        F, B_d, Q_d, _R = discretise(lin, q, 0.01, 0.01)
        assert F.tobytes() == e[n:, n:].T.tobytes()
        Q_want = F @ e[:n, n:]
        assert Q_d.tobytes() == (0.5 * (Q_want + Q_want.T)).tobytes()
        mb = np.zeros((n + 1, n + 1))
        mb[:n, :n], mb[:n, n:] = lin.A, lin.B
        assert B_d.tobytes() == scipy.linalg.expm(mb * 0.01)[:n, n:].tobytes()


def test_a_damaged_a_cut_or_a_foreign_file_is_no_answer(store):
    m = _matrices(2)[3]
    design.expm(m)
    (path,) = store.folder.iterdir()
    key = design.expm_key(np.ascontiguousarray(m))
    assert store.get(key) == scipy.linalg.expm(m).tobytes()
    good = path.read_bytes()
    for bad in (good[:-1], good[:10], b"", bytes([good[0] ^ 1]) + good[1:]):
        path.write_bytes(bad)
        assert store.get(key) is None
        design._REMEMBERED.expm.clear()
        assert design.expm(m).tobytes() == scipy.linalg.expm(m).tobytes()  # asked SciPy again, and stored again
        assert path.read_bytes() == good
    other = DesignStore(store.folder, b"another scipy")  # the same folder, another solver: not its answer
    assert other.get(key) is None


def test_an_unwritable_folder_keeps_results_in_the_process(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    design.use_store(DesignStore(blocker / "design", b"s"))
    design._REMEMBERED.expm.clear()
    try:
        m = _matrices(3)[2]
        assert design.expm(m).tobytes() == scipy.linalg.expm(m).tobytes()
    finally:
        design.use_store(None)
        design._REMEMBERED.expm.clear()


def test_past_max_files_the_oldest_quarter_goes(tmp_path, monkeypatch):
    from autopilot.shell import design_store

    monkeypatch.setattr(design_store, "MAX_FILES", 8)
    s = DesignStore(tmp_path / "d", b"s")
    keys = [f"k{i}".encode() for i in range(9)]
    for i, key in enumerate(keys[:8]):
        s.put(key, b"v%d" % i)
        os.utime(s._path(key), ns=(i * 10**9, i * 10**9))  # written one second apart, oldest first
    assert all(s.get(k) is not None for k in keys[:8])  # at the limit: all kept
    s.put(keys[8], b"v8")  # the ninth: the folder goes down to 6, the oldest first
    kept = [k for k in keys if s.get(k) is not None]
    assert kept == keys[3:]
    assert not [p for p in s.folder.iterdir() if p.name.startswith(".new-")]  # no temporary file left


def test_the_folder_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "c"))
    assert default_folder() == tmp_path / "c"
    for off in ("off", "", "0"):
        monkeypatch.setenv(CACHE_ENV, off)
        assert default_folder() is None and DesignStore.default() is None
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert default_folder() == tmp_path / "x" / "vtol-sitl" / "design"


# A flight core built and stepped as a vehicle builds it (the store installed first), in a fresh process: whether
# SciPy was imported, and the filter's matrices.
PROBE = """
import sys
from autopilot.core import design
from autopilot.core.flight import FlightCore
from autopilot.core.params import ParamSet
from autopilot.core.records import CoreInputs
from autopilot.shell.design_store import DesignStore
design.use_store(DesignStore.default())
core = FlightCore(ParamSet())
for k in range(300):
    core.control(CoreInputs(k * 0.01, 1013.25, 15.0), 0.01)
    core.finish()
print("scipy" in sys.modules, core.estimation.kf._matrices(0.01))
"""


def test_a_second_vehicle_starts_without_scipy(tmp_path):
    env = dict(os.environ, **{CACHE_ENV: str(tmp_path / "cache")})
    runs = [
        subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120, check=True)
        for _ in range(2)
    ]
    (first_scipy, first_mats), (second_scipy, second_mats) = (r.stdout.strip().split(" ", 1) for r in runs)
    assert first_scipy == "True" and second_scipy == "False"
    assert first_mats == second_mats
    assert any(Path(tmp_path / "cache").iterdir())
