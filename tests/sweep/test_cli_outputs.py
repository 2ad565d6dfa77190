"""``vtol-sweep`` end to end on a small sweep: one JSON object with ``--json``, one summary line without, the
summary's figures, and the three PNGs (histograms with the criteria, pass/fail scatter, envelope)."""

from __future__ import annotations

import json

import pytest

from sim_bridge.sweep import cli
from sim_bridge.sweep.plots import most_varied, worst_run
from sim_bridge.sweep.spec import load

pytestmark = pytest.mark.closed_loop

SPEC = """
[sweep]
scenario = "land"
runs = 12
seed = 2
[scenario]
alt_m = 3.0
hold_s = 1.0
[vary]
"sim.mass" = { uniform = [2.2, 2.8] }
"sim.baro_noise" = { uniform = [0.05, 0.3] }
"sim.drag" = { uniform = [0.49, 0.51] }
[criteria]
overshoot_pct = "<= 5"
touchdown_speed_mps = "<= 1.0"
"""


def test_json_line_summary_and_plots(tmp_path, capsys):
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SPEC)
    out = tmp_path / "out"
    assert cli.main([str(spec_path), "--out", str(out), "--workers", "1", "--json"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1
    s = json.loads(lines[0])
    assert s["runs"] == 12 and s["passed"] + s["failed"] + s["errored"] == 12 and s["workers"] == 1
    assert s == json.loads((out / "summary.json").read_text()) | {"plots": s["plots"], "out": str(out)}
    td = s["metrics"]["touchdown_speed_mps"]
    assert 0.3 < td["p50"] <= td["p95"] <= td["p99"] <= td["max"] < 2.0  # LAND_SPEED is 50 cm/s
    for name in ("histograms.png", "scatter.png", "envelope.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    spec = load(spec_path)
    from sim_bridge.sweep.outputs import read_results

    rows = read_results(out, spec)
    assert most_varied(spec, rows) == ["sim.baro_noise", "sim.mass"]  # drag barely varies
    worst = worst_run(spec, rows)
    assert worst["overshoot_pct"] == max(r["overshoot_pct"] for r in rows)


def test_summary_line_and_progress_without_json(tmp_path, capsys):
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SPEC.replace("runs = 12", "runs = 3"))
    assert cli.main([str(spec_path), "--out", str(tmp_path / "o"), "--workers", "1", "--no-plots"]) == 0
    got = capsys.readouterr()
    assert got.out.count("\n") == 1 and got.out.startswith("vtol-sweep: 3 runs (3 flown now), ")
    assert "| 3/3 [" in got.err and "run/s" in got.err  # tqdm's bar, on stderr
