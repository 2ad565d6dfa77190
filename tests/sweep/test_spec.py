"""Spec reading and refusal (issue 14, must-show 4): one line, exit 2, before any run starts."""

from __future__ import annotations

import pytest

from sim_bridge.sweep import cli, runner
from sim_bridge.sweep.spec import SpecError, parse

pytestmark = pytest.mark.unit

GOOD = """
[sweep]
scenario = "takeoff"
runs = 20
seed = 3
[scenario]
alt_m = 5.0
hold_s = 1.0
[vary]
"sim.mass" = { uniform = [2.0, 3.0] }
"sim.baro_noise" = { normal = [0.1, 0.02] }
"param.ALT_KP" = { values = [0.4, 0.5, 0.6] }
[criteria]
overshoot_pct = "<= 2"
"""


def refused(tmp_path, monkeypatch, capsys, text: str) -> str:
    """Runs the CLI on ``text``; asserts exit 2, one line on stderr, nothing flown or written; returns the line."""
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    out = tmp_path / "out"

    def no_run(*_a, **_k):
        raise AssertionError("a run started")

    monkeypatch.setattr(runner, "run_sweep", no_run)
    assert cli.main([str(spec), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("vtol-sweep: "), err
    assert not out.exists()
    return err


def test_a_good_spec_parses_with_its_runs_and_criteria():
    import tomllib

    spec = parse(tomllib.loads(GOOD))
    assert spec.total_runs == 20 and spec.grid is None and spec.scenario.alt_m == 5.0
    assert [str(c) for c in spec.criteria] == ["overshoot_pct <= 2"]
    a, b = spec.inputs(7), spec.inputs(7)
    assert a == b and a != spec.inputs(8)
    assert 2.0 <= a.values["sim.mass"] <= 3.0 and a.values["param.ALT_KP"] in (0.4, 0.5, 0.6)
    assert a.truth.mass_kg == a.values["sim.mass"] and a.params["ALT_KP"] == a.values["param.ALT_KP"]


def test_an_all_values_spec_flies_the_grid_repeat_times():
    import tomllib

    doc = tomllib.loads(GOOD.replace('{ uniform = [2.0, 3.0] }', "{ values = [2.0, 3.0] }")
                        .replace("{ normal = [0.1, 0.02] }", "{ values = [0.1] }") + "\n")  # fmt: skip
    doc["sweep"]["repeat"] = 2
    spec = parse(doc)
    assert spec.total_runs == 2 * 1 * 3 * 2
    points = [tuple(spec.inputs(k).values.values()) for k in range(spec.total_runs)]
    assert points[:6] == points[6:] and len(set(points)) == 6
    assert spec.inputs(0).noise_seed != spec.inputs(6).noise_seed  # the repeat has its own noise


@pytest.mark.parametrize(
    "edit, expected",
    [
        (('"sim.mass"', '"sim.mas"'), "unknown key 'sim.mas'; nearest valid keys: sim.mass"),
        (('"sim.mass"', '"sim.baro_drift"'), "nearest valid keys: sim.baro_drift_mps"),
        (('"param.ALT_KP"', '"param.ALT_XX"'), "nearest valid keys: param.ALT_"),
        (('"sim.mass" = { uniform = [2.0, 3.0] }', '"sim.ku" = { values = [30.0, 0.0] }'), "--ku 0.0: must be > 0"),
        (('"sim.mass" = { uniform = [2.0, 3.0] }', '"sim.no_gps" = { values = [0.5] }'), "the flag --no-gps: 0 or 1"),
        (('"sim.mass" = { uniform = [2.0, 3.0] }', '"sim.battery_cells" = { values = [3.5] }'), "a whole number"),
        (('"sim.mass" = { uniform = [2.0, 3.0] }', '"inject.baro.melted" = { values = [3.0] }'), "nearest valid"),
        (('"sim.mass" = { uniform = [2.0, 3.0] }', '"inject.baro.stuck" = { values = [-1.0] }'), "a time >= 0"),
        (("runs = 20", "runs = 20\nworkers = 2"), "[sweep] unknown key 'workers'; valid keys: scenario, runs"),
        (("hold_s = 1.0", "hold_time = 1.0"), "[scenario] unknown key 'hold_time'"),
        (("[criteria]", "[critera]"), "unknown section [critera]"),
        (("uniform = [2.0, 3.0]", "uniform = [3.0, 2.0]"), "uniform = [lo, hi] with lo <= hi"),
        (("uniform = [2.0, 3.0]", "gauss = [2.0, 3.0]"), "give exactly one of uniform, normal, values"),
        (("normal = [0.1, 0.02]", "normal = [0.1, -0.02]"), "std >= 0"),
        (("values = [0.4, 0.5, 0.6]", "values = [0.4, 50.0]"), "leaves ALT_KP's range"),
        (("values = [0.4, 0.5, 0.6]", "values = []"), "takes a list of numbers"),
        (('overshoot_pct = "<= 2"', 'overshoot_pct = "<= -1"'), "impossible, overshoot_pct is never below 0"),
        (('overshoot_pct = "<= 2"', 'hold_rms_m = "< 0"'), "impossible"),
        (('overshoot_pct = "<= 2"', 'touchdown_speed_mps = "<= 1"'), "never lands"),
        (('overshoot_pct = "<= 2"', 'overshoot = "<= 2"'), "unknown metric; valid metrics: time_to_reach_s"),
        (('overshoot_pct = "<= 2"', 'overshoot_pct = "about 2"'), 'write it as "<= 2"'),
        (('scenario = "takeoff"', 'scenario = "mission"'), 'needs plan = "FILE.plan"'),
        (('scenario = "takeoff"', 'mode = "hitl"'), "mode = 'hitl': use one of closed_loop, sitl"),
        (("runs = 20", "runs = 0"), "each must be 1"),
        (("[sweep]", "[sweep\n"), "not TOML"),
    ],
)
def test_a_bad_spec_is_refused_in_one_line_before_any_run(tmp_path, monkeypatch, capsys, edit, expected):
    assert edit[0] in GOOD
    line = refused(tmp_path, monkeypatch, capsys, GOOD.replace(edit[0], edit[1], 1))
    assert expected in line, line


def test_parse_raises_spec_error():
    with pytest.raises(SpecError):
        parse({"sweep": {"runs": "many"}})
