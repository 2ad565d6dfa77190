"""The runner on a LocalCluster (issue 14, must-show 1): the same results for 1 and 2 workers, bit for bit, and
``--resume`` flies exactly the runs missing from the folder; a run that raises is recorded, not fatal."""

from __future__ import annotations

import json
import shutil
import tomllib

import pyarrow.parquet as pq
import pytest

from sim_bridge.batch.flight_metrics import METRICS
from sim_bridge.sweep import cli, outputs
from sim_bridge.sweep.runner import run_sweep
from sim_bridge.sweep.spec import parse

pytestmark = pytest.mark.closed_loop

SPEC = """
[sweep]
scenario = "takeoff"
runs = 200
seed = 5
[scenario]
alt_m = 2.0
hold_s = 0.5
[vary]
"sim.mass" = { uniform = [2.3, 2.7] }
"sim.baro_noise" = { normal = [0.1, 0.02] }
"sim.gust_n" = { uniform = [0.0, 1.0] }
"param.ALT_KD" = { values = [1.1, 1.3, 1.5] }
[criteria]
overshoot_pct = "<= 20"
"""


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The same 200-run sweep with 1 and with 2 workers."""
    spec = parse(tomllib.loads(SPEC))
    root = tmp_path_factory.mktemp("sweep")
    one = run_sweep(spec, root / "w1", workers=1, progress=False)
    two = run_sweep(spec, root / "w2", workers=2, progress=False)
    return spec, root, one, two


def metric_table(path):
    return pq.read_table(path).select(["run", "noise_seed", *METRICS, "passed", "error"])


def test_one_and_two_workers_give_identical_results(swept):
    spec, root, one, two = swept
    a, b = metric_table(root / "w1" / outputs.RESULTS), metric_table(root / "w2" / outputs.RESULTS)
    assert a.num_rows == b.num_rows == 200
    assert a.equals(b)
    assert a.column("run").to_pylist() == list(range(200))
    assert (
        pq.read_table(root / "w1" / outputs.RESULTS)
        .column("alt_trace_m")
        .equals(pq.read_table(root / "w2" / outputs.RESULTS).column("alt_trace_m"))
    )
    s1, s2 = (json.loads((root / w / outputs.SUMMARY).read_text()) for w in ("w1", "w2"))
    assert s1["workers"] == 1 and s2["workers"] == 2 and s1["metrics"] == s2["metrics"]
    assert s1["runs"] == 200 and s1["errored"] == 0 and 0 < s1["passed"] <= 200
    assert s1["passed_by_criterion"] == {"overshoot_pct <= 20": s1["passed"]} and s1["loop"] == "lean"
    vehicle_s = sum(pq.read_table(root / "w1" / outputs.RESULTS).column("vehicle_s").to_pylist())
    assert s1["realtime_factor_per_worker"] == pytest.approx(vehicle_s / s1["wall_s"])
    # the flights really differ from run to run (the inputs are drawn, not constant)
    assert len(set(a.column("max_thrust_n").to_pylist())) == 200


def test_resume_flies_exactly_the_deleted_runs(swept, tmp_path):
    spec, root, one, _two = swept
    out = tmp_path / "w1"
    shutil.copytree(root / "w1", out)  # the fixture's sweep stays as it was for the other tests
    path = out / outputs.RESULTS
    full = pq.read_table(path)
    deleted = sorted(range(3, 200, 4))[:50]
    keep = [k for k in range(200) if k not in deleted]
    pq.write_table(full.take(keep), path)  # the schema's metadata (the spec's fingerprint) comes along
    again = run_sweep(spec, out, workers=2, resume=True, progress=False)
    assert sorted(again.flown) == deleted
    assert again.summary["flown_now"] == 50 and again.summary["runs"] == 200
    assert pq.read_table(path).equals(full)


def test_resume_with_another_spec_is_refused(swept, capsys):
    _spec, root, _one, _two = swept
    other = root / "other.toml"
    other.write_text(SPEC.replace("seed = 5", "seed = 6"))
    assert cli.main([str(other), "--out", str(root / "w2"), "--resume", "--no-progress", "--no-plots"]) == 2
    assert "written by a different spec" in capsys.readouterr().err


def test_a_run_that_raises_is_recorded_as_errored(tmp_path):
    # a mass <= 0 is refused by the sim's configuration: every run drawing one errors, the others fly (a uniform
    # reaching it would be refused before any run; a normal's tail is not)
    text = SPEC.replace("runs = 200", "runs = 6").replace("uniform = [2.3, 2.7]", "normal = [1.0, 1.5]")
    spec = parse(tomllib.loads(text))
    res = run_sweep(spec, tmp_path, workers=1, progress=False)
    errored = [r for r in res.rows if r["error"]]
    assert errored and len(errored) < 6
    assert all("--mass" in r["error"] and "must be > 0" in r["error"] for r in errored)
    assert all(r["sim.mass"] <= 0 for r in errored) and res.summary["errored"] == len(errored)
