"""Consistency of the IMU-predicting filter (:mod:`autopilot.core.imu_filter`) over a seeded Monte-Carlo, as
:mod:`.consistency` studies the three-state filter: ``python -m sim_bridge.batch.consistency_imu``.

Each run draws its truth from the filter's own model at the default parameters (KF_ACC_NSE, KF_ABIAS_NSE, KF_R,
KF_Q_BIAS, ALT_GPS_NOISE, ALT_RNG_NOISE): x₀ ~ N(x̂₀, P₀), x_k+1 = F·x_k + B·a_k + w_k, the measured acceleration
a_k a seeded manoeuvre, w_k the accelerometer's noise through g = [dt/2, 1, 0, 0] and the two biases' random walks;
the barometer z = alt + bias + v every tick, GPS altitude every 20th tick and the rangefinder every 5th. The mean
NEES across the runs must lie inside the two-sided 95 % bounds of χ²(4N)/N (each state alone: χ²(N)/N) on about 95 %
of the ticks, and the normalised innovations must be white (lag-1 autocorrelation near 0).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from autopilot.core.estimator import KfConfig
from autopilot.core.fusion import HeightGate
from autopilot.core.imu_filter import ImuAltitudeKF
from autopilot.core.params import ParamSet

from .consistency import GPS_EVERY, RNG_EVERY, SETTLE_S, lag1, summary

N_STATES = 4


def _filter(p: ParamSet) -> ImuAltitudeKF:
    cfg = KfConfig(q_alt=p["KF_Q_ALT"], q_climb=p["KF_Q_CLIMB"], r_alt=p["KF_R"], gate_nis=p["KF_GATE"])
    return ImuAltitudeKF(cfg, p["KF_ACC_NSE"], p["KF_ABIAS_NSE"], q_bias=p["KF_Q_BIAS"])


def _run(g: np.random.Generator, p: ParamSet, n: int, dt_s: float) -> tuple[np.ndarray, np.ndarray, dict]:
    """One run: the errors (n, 4), the covariances (n, 4, 4) and each source's normalised innovations."""
    kf = _filter(p)
    r_baro = p["KF_R"] / dt_s
    gates = {"gps": HeightGate(p["ALT_GPS_NOISE"] ** 2, 1e9), "rng": HeightGate(p["ALT_RNG_NOISE"] ** 2, 1e9)}
    x = g.multivariate_normal(np.zeros(N_STATES), kf.P)
    t = np.arange(n) * dt_s
    accel = 1.5 * np.sin(2 * np.pi * t / g.uniform(3.0, 10.0)) + 0.5 * g.standard_normal(n)
    nv = kf.acc_nse_mps2 * dt_s * g.standard_normal(n)  # the delta-velocity noise
    nb = math.sqrt(kf.q_bias * dt_s) * g.standard_normal(n)
    na = kf.abias_nse_mps3 * dt_s * g.standard_normal(n)
    errors, covs = np.zeros((n, N_STATES)), np.zeros((n, N_STATES, N_STATES))
    innov: dict[str, list] = {"baro": [], "gps": [], "rng": []}
    h2 = 0.5 * dt_s * dt_s
    for k in range(n):
        if k:
            a = float(accel[k])
            kf.predict(dt_s, a)
            h, v, bb, ba = x
            x = np.array([h + dt_s * v + h2 * (a - ba) + 0.5 * dt_s * nv[k], v + dt_s * (a - ba) + nv[k],
                          bb + nb[k], ba + na[k]])  # fmt: skip
        st = kf.fuse_baro(float(x[0] + x[2] + math.sqrt(r_baro) * g.standard_normal()), r_baro)
        innov["baro"].append(st.innovation_m / math.sqrt(st.innovation_var_m2))
        for name, every in (("gps", GPS_EVERY), ("rng", RNG_EVERY)):
            if k % every == 0:
                gate = gates[name]
                st = kf.fuse_height(float(x[0] + math.sqrt(gate.var_m2) * g.standard_normal()), gate)
                innov[name].append(st.innovation_m / math.sqrt(st.innovation_var_m2))
        errors[k] = x - kf.x
        covs[k] = kf.P
    return errors, covs, innov


def monte_carlo(n_runs: int = 200, duration_s: float = 20.0, dt_s: float = 0.01, seed: int = 0) -> dict:
    p = ParamSet()
    n = int(round(duration_s / dt_s))
    k0 = int(round(SETTLE_S / dt_s))
    nees = np.zeros((n_runs, n))
    nes = np.zeros((n_runs, n, N_STATES))
    lag1s: dict[str, list] = {"baro": [], "gps": [], "rng": []}
    for run in range(n_runs):
        errors, covs, innov = _run(np.random.default_rng([seed, run]), p, n, dt_s)
        nees[run] = np.einsum("ki,ki->k", errors, np.linalg.solve(covs, errors[:, :, None])[:, :, 0])
        nes[run] = errors * errors / np.diagonal(covs, axis1=1, axis2=2)
        for name, seq in innov.items():
            arr = np.asarray(seq)
            lag1s[name].append(lag1(arr[len(arr) // 4 :]))
    return summary(nees, nes, k0, lag1s)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Monte-Carlo consistency of the IMU-predicting altitude filter.")
    ap.add_argument("--runs", type=int, default=200, help="runs (default %(default)s)")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds per run (default %(default)s)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    print(json.dumps(monte_carlo(args.runs, args.duration, seed=args.seed), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
