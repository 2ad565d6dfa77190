"""vtol-bench's --sim-arg and --compare-sim-arg (sim_bridge.tools.bench.report): the options reach every lockstep
run's sim, the compared runs interleave with the main ones (ABBA), and the ratio is main over compared."""

import math

import pytest

from sim_bridge.tools.bench import report
from sim_bridge.tools.bench.cli import build_parser

pytestmark = pytest.mark.unit


def test_compared_runs_interleave_and_carry_their_options(monkeypatch):
    calls = []

    def lockstep(lock_s, spin_us=0, sensors="default", sim_args=()):
        calls.append(("lock", spin_us, tuple(sim_args)))
        return {"speedup": 10.0 if "--no-imu" in sim_args else 9.0, "cores": {}}

    def pingpong(steps, cores, fast=False, spin_us=0):
        calls.append(("pp", spin_us, fast))
        return {"speedup": 1.0, "steps_per_s": 100.0}

    monkeypatch.setattr(report, "run_lockstep", lockstep)
    monkeypatch.setattr(report, "run_pingpong", pingpong)
    args = build_parser().parse_args(["--sim-arg=--no-gps", "--compare-sim-arg=--no-imu", "--runs", "2"])
    res, compared = report._lockstep_runs(args, {"default": 500, "one_core": 0}, 2, 30.0, 100)
    locks = [c for c in calls if c[0] == "lock"]
    main, other, one_core = (
        ("lock", 500, ("--no-gps",)),
        ("lock", 500, ("--no-gps", "--no-imu")),
        ("lock", 0, ("--no-gps",)),
    )
    assert locks == [main, other, one_core, other, main, one_core]  # ABBA: drift in the load cancels
    assert len(res["default"]["lock"]) == len(res["one_core"]["lock"]) == len(compared) == 2
    cmp = report._compare(args, [9.0, 9.0], compared)
    assert cmp["sim_args"] == ["--no-gps", "--no-imu"] and cmp["lockstep_runs"] == [10.0, 10.0]
    assert cmp["speedup_ratio"] == pytest.approx(0.9)
    assert report._compare(build_parser().parse_args([]), [9.0], []) is None


def test_the_ratio_pairs_each_run_with_the_compared_run_beside_it():
    # The machine slows by half for the second pair: each pair shares it, the two medians do not.
    args = build_parser().parse_args(["--compare-sim-arg=--no-imu", "--runs", "3"])
    main, compared = [80.0, 40.0, 82.0], [{"speedup": s} for s in (100.0, 50.0, 48.0)]
    cmp = report._compare(args, main, compared)
    assert cmp["pair_ratios"] == pytest.approx([0.8, 0.8, 82.0 / 48.0])
    assert cmp["speedup_ratio"] == pytest.approx(0.8)
    assert cmp["ratio_of_medians"] == pytest.approx(80.0 / 50.0)


@pytest.mark.parametrize("n", [5, 6, 7, 10, 21, 31, 60])
def test_the_ratio_carries_a_distribution_free_95_percent_interval_for_its_median(n):
    from scipy.stats import binom

    values = [float(k) for k in range(n, 0, -1)]  # the ranks, unsorted
    lo, hi = report.median_ci(values)
    # The reference: the largest j with 2 P(B <= j - 1) <= 0.05, B ~ Binomial(n, 1/2).
    ranks = [j for j in range(1, n + 1) if 2.0 * binom.cdf(j - 1, n, 0.5) <= 0.05]
    if not ranks:
        assert n < 6 and math.isnan(lo) and math.isnan(hi)
        return
    j = max(ranks)
    assert (lo, hi) == (float(j), float(n + 1 - j))
    assert 1.0 - 2.0 * binom.cdf(j - 1, n, 0.5) >= 0.95 > 1.0 - 2.0 * binom.cdf(j, n, 0.5)  # the tightest such


def test_the_interval_is_in_the_json_beside_the_ratio():
    args = build_parser().parse_args(["--compare-sim-arg=--no-imu", "--runs", "8"])
    main = [80.0, 40.0, 82.0, 81.0, 79.0, 60.0, 70.0, 90.0]
    cmp = report._compare(args, main, [{"speedup": 100.0}] * 8)
    lo, hi = cmp["speedup_ratio_ci95"]
    assert lo <= cmp["speedup_ratio"] <= hi and (lo, hi) == (0.4, 0.9)  # n = 8: the 1st and 8th of the sorted pairs


def test_realtime_runs_pair_each_run_with_its_own_floor(monkeypatch):
    """--realtime-runs N: each rate's run beside an empty loop of its own, the empty loop first on every other pass
    (ABBA), the p99 over the floor of every pair, their median and its interval; the first pair's figures stay the
    rate's headline ones (the table and the JSON keys of one run)."""
    calls, p99 = [], iter(range(200, 300, 10))

    def realtime(rate, s):
        calls.append(("vehicle", rate))
        return {"rate_hz": rate, "lateness_p99_us": float(next(p99)), "cpu_autopilot_pct": 3.0}

    def baseline(rate, s):
        calls.append(("floor", rate))
        return {"lateness_p99_us": 100.0}

    monkeypatch.setattr(report, "run_realtime", realtime)
    monkeypatch.setattr(report, "run_baseline", baseline)
    rt = report._realtime_runs(3, 20.0)
    assert calls == [("vehicle", 100.0), ("floor", 100.0), ("vehicle", 400.0), ("floor", 400.0),
                     ("floor", 100.0), ("vehicle", 100.0), ("floor", 400.0), ("vehicle", 400.0),
                     ("vehicle", 100.0), ("floor", 100.0), ("vehicle", 400.0), ("floor", 400.0)]  # fmt: skip
    assert rt["100"]["p99_over_floor_runs"] == [2.0, 2.2, 2.4] and rt["400"]["p99_over_floor_runs"] == [2.1, 2.3, 2.5]
    assert rt["100"]["p99_over_floor"] == 2.2 and rt["100"]["lateness_p99_us"] == 200.0
    assert len(rt["400"]["runs"]) == 2 and rt["400"]["baseline"] == {"lateness_p99_us": 100.0}
    assert all(math.isnan(x) for x in rt["100"]["p99_over_floor_ci95"])  # three pairs give no 95 % interval
    floor = {"lateness_p50_us": 1.0, "lateness_p99_us": 100.0, "lateness_max_us": 1.0, "ticks": 1, "cpu_pct": 1.0}
    one = {"missed": 0, "ticks": 1, "lateness_p50_us": 1.0, "lateness_max_us": 1.0, "cpu_sim_pct": 1.0}
    lines = report._realtime_lines({"realtime": {"100": rt["100"] | one | {"baseline": floor}}})
    assert "p99 over the floor 2.20 (median of 3 pairs: 2.00, 2.20, 2.40" in lines[-1]


def test_realtime_runs_must_be_positive(capsys):
    from sim_bridge.tools.bench.cli import main

    assert main(["--realtime-runs", "0"]) == 2
    assert "--realtime-runs must be >= 1" in capsys.readouterr().err
