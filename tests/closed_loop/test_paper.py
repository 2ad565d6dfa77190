"""The paper's numbers, reproduced by ``vtol-paper --json`` (issue 2, must-show items 1-5)."""

import json

import pytest

from sim_bridge.batch import paper

pytestmark = pytest.mark.closed_loop


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert paper.main(["--out", str(out), "--json"]) == 0
    data = json.loads(buf.getvalue())
    data["_out"] = out
    return data


def test_design_numbers(report):
    assert abs(report["u_eq"] - 0.9042) < 1e-4
    k = report["lqe_gain"]
    assert abs(k[0] - 3.8608) < 5e-4 and abs(k[1] - 2.4528) < 5e-4
    assert report["A"] == [[0.0, 1.0], [0.0, -0.2]]
    assert abs(report["B"][1][0] - 21.70) < 5e-3 and report["B"][0][0] == 0.0
    assert report["C"] == [[1.0, 0.0]] and report["D"] == [[0.0]]


def test_hover_is_still(report):
    assert report["hover"]["max_abs_alt_m"] < 1e-9
    assert report["hover"]["max_abs_climb_mps"] < 1e-9


def test_r_sweep_shows_three_regimes(report):
    rows = {r["R"]: r for r in report["r_sweep"]}
    assert set(rows) == {0.01, 10000.0, 1e-6}
    under, over, balanced = rows[1e-6], rows[10000.0], rows[0.01]
    assert under["alt_rmse_m"] >= 0.8 * under["meas_rmse_m"]
    assert under["climb_rmse_mps"] == max(r["climb_rmse_mps"] for r in rows.values())
    assert over["ramp_lag_s"] == max(r["ramp_lag_s"] for r in rows.values())
    assert balanced["alt_rmse_m"] == min(r["alt_rmse_m"] for r in rows.values())


def assert_paper_profile(s):
    assert s["overshoot_pct"] <= 0.5
    assert 2.0 <= s["peak_climb_mps"] <= 3.0
    assert s["t_within_2pct_s"] <= 12.0
    assert s["t_within_0p5pct_s"] <= 20.0
    assert s["thrust_saturated_s"] <= 0.5
    assert s["thrust_max_n"] <= s["thrust_limit_n"]


def test_paper_profile(report):
    assert_paper_profile(report["step_paper"])


def test_the_shipped_observer_keeps_the_paper_profile(report):
    """Must-show 5's other half: the shipped parameters (the disturbance observer on) fly the raw step within the
    paper's figures, and within a few hundredths of the paper's loop on each."""
    paper, shipped = report["step_paper"], report["step_shipped"]
    assert report["dob"]["ALT_DOB_EN"] == 1
    assert_paper_profile(shipped)
    assert abs(shipped["overshoot_pct"] - paper["overshoot_pct"]) < 0.05
    assert abs(shipped["peak_climb_mps"] - paper["peak_climb_mps"]) < 0.05
    for key in ("t_within_2pct_s", "t_within_0p5pct_s"):
        assert abs(shipped[key] - paper[key]) <= 0.1, key


def test_beyond_the_paper_wind(report):
    rows = {r["case"]: r for r in report["beyond_wind"]}
    paper, shipped = rows["paper loop (ALT_DOB_EN 0)"], rows["shipped (disturbance observer)"]
    assert shipped["hold_rms_m"] < 0.3 < paper["hold_rms_m"]
    assert "## Beyond the paper: vertical wind" in (report["_out"] / "report.md").read_text()


def test_shaped_profile(report):
    s = report["step_shaped"]
    assert s["overshoot_pct"] <= 1.0
    assert s["t_within_2pct_s"] <= 6.0


def test_report_files_written(report):
    out = report["_out"]
    assert (out / "report.md").read_text().startswith("# vtol-sitl")
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 6 and all((out / p).stat().st_size > 10_000 for p in pngs)  # the paper's 4, beyond's 2
    assert "## Beyond the paper: baro drift" in (out / "report.md").read_text()


def test_beyond_the_paper_fused_holds_and_baro_only_drifts(report):
    rows = {r["case"]: r for r in report["beyond_paper"]}
    baro, fused = rows["baro only (paper)"], rows["GPS fused, 0.3 m / 2 s receiver"]
    assert baro["alt_error_final_m"] > 2.5 and abs(baro["true_alt_final_m"] - 10.0) > 2.5
    assert fused["alt_error_rms_m"] < 0.5 and fused["bias_error_rms_m"] < 0.3
