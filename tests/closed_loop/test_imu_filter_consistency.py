"""Must-show 3: the IMU-predicting filter is consistent over a 200-run seeded Monte-Carlo at the default noise
settings (NEES inside the 95 % chi-square bounds, each state too; innovations white)."""

import pytest

from sim_bridge.batch.consistency_imu import monte_carlo

pytestmark = [pytest.mark.closed_loop, pytest.mark.slow]


def test_200_runs_are_consistent_and_white():
    r = monte_carlo(n_runs=200, duration_s=10.0, seed=1)
    print(f"\n{r}")
    lo, hi = r["nees_bounds"]
    assert lo < r["nees_mean"] < hi
    assert r["nees_in_bounds"] > 0.9
    slo, shi = r["state_bounds"]
    for mean, inside in zip(r["state_mean"], r["state_in_bounds"]):
        assert slo < mean < shi
        assert inside > 0.9
    for name, rho in r["innovation_lag1"].items():
        assert abs(rho) < 0.1, name
