"""A sweep's mission scenario: the plan file read as the ground station reads it and checked as the vehicle checks
an upload (refused in one line before any run), flown on the lean loop with the mission figures."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from sim_bridge.sweep import cli

pytestmark = pytest.mark.closed_loop

EXAMPLES = Path(__file__).parents[2] / "examples" / "missions"

SPEC = """
[sweep]
scenario = "mission"
runs = 4
seed = 2
[scenario]
plan = "six_items.plan"
[vary]
"sim.baro_noise" = { uniform = [0.05, 0.15] }
[criteria]
reached_err_max_m = "<= 0.5"
hold_err_max_s = "<= 0.011"
touchdown_speed_mps = "<= 1"
landed_disarmed = ">= 1"
"""


def test_a_mission_sweep_flies_the_plan_and_reports_each_item(tmp_path, capsys):
    shutil.copy(EXAMPLES / "six_items.plan", tmp_path)
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    assert cli.main([str(spec), "--out", str(tmp_path / "out"), "--workers", "1", "--no-plots", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["runs"], summary["passed"], summary["errored"]) == (4, 4, 0)
    m = summary["metrics"]
    assert m["items_reached"]["max"] == 6 and m["items_reached"]["p50"] == 6
    assert m["hold_err_max_s"]["max"] <= 0.011  # the three holds, to the tick
    assert 30.0 < m["mission_time_s"]["max"] < 60.0  # 39 s of vehicle time: the plan, not a timeout


@pytest.mark.parametrize(
    "plan, expected",
    [
        ("missing.plan", "missing.plan"),
        ("bad.waypoints", "UNSUPPORTED"),  # DO_SET_SERVO: the vehicle would refuse the upload
        (None, 'needs plan = "FILE.plan"'),
    ],
)
def test_a_plan_the_vehicle_would_refuse_is_refused_before_any_run(tmp_path, capsys, plan, expected):
    (tmp_path / "bad.waypoints").write_text(
        "QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t47.4\t8.5\t0\t1\n1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t5\t1\n"
        "2\t0\t2\t183\t1\t1500\t0\t0\t0\t0\t0\t1\n"
    )
    text = SPEC.replace('plan = "six_items.plan"\n', f'plan = "{plan}"\n' if plan else "")
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    assert cli.main([str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0]
    assert not (tmp_path / "out").exists()


def test_mission_figures_are_refused_for_other_scenarios(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\nscenario = "land"\nruns = 2\n[criteria]\nitems_reached = ">= 3"\n')
    assert cli.main([str(spec), "--out", str(tmp_path / "out")]) == 2
    assert 'only a scenario = "mission" has items_reached' in capsys.readouterr().err
