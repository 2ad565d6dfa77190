"""Consistency of the three-state filter over a seeded Monte-Carlo (Bar-Shalom, Li & Kirubarajan, *Estimation with
Applications to Tracking and Navigation*, section 5.4): ``python -m sim_bridge.batch.consistency``.

Each run draws its truth from the filter's own model at the default parameters (KF_Q_ALT, KF_Q_CLIMB, KF_R,
KF_Q_BIAS, ALT_GPS_NOISE, ALT_RNG_NOISE): x₀ ~ N(x̂₀, P₀), x_k+1 = F·x_k + B·δu_k + w_k with w ~ N(0, Q_d), the
barometer z = alt + bias + v every tick (variance R_d), GPS altitude every 20th tick and the rangefinder every 5th
with their variances. Over N runs the normalised estimation error squared ε = eᵀ·P⁻¹·e, averaged across the runs at
each tick, must lie inside the two-sided 95 % bounds of χ²(3N)/N (each state alone: χ²(N)/N) on about 95 % of the
ticks, and the normalised innovations must be white (lag-1 autocorrelation near 0). This tests the filter's
equations and their covariance bookkeeping, not how well the paper's noise settings describe the plant (they are
a tuning: the barometer's R = 0.01/dt is a 1 m sigma for a 0.1 m sensor).

The chi-square quantiles come from the Wilson–Hilferty approximation (accurate to well under 1 % for k ≥ 100).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from autopilot.core.estimator import KfConfig
from autopilot.core.fusion import AltitudeKF3, HeightGate
from autopilot.core.model import VehicleModel
from autopilot.core.params import ParamSet

Z_975 = 1.959963984540054
GPS_EVERY, RNG_EVERY = 20, 5
SETTLE_S = 5.0  # ticks before this are left out (the initial transient of P)


def chi2_bounds(dof: int) -> tuple[float, float]:
    """Two-sided 95 % bounds of a chi-square with ``dof`` degrees of freedom (Wilson–Hilferty)."""
    c = 2.0 / (9.0 * dof)
    return tuple(dof * (1.0 - c + z * math.sqrt(c)) ** 3 for z in (-Z_975, Z_975))  # type: ignore[return-value]


def lag1(x: np.ndarray) -> float:
    x = x - x.mean()
    return float(np.dot(x[:-1], x[1:]) / np.dot(x, x))


def summary(nees: np.ndarray, nes: np.ndarray, k0: int, lag1s: dict[str, list[float]]) -> dict:
    """The study's figures from every run's NEES (runs × ticks), each state's normalised error (runs × ticks ×
    states) and each source's innovation lag-1 autocorrelations, the first ``k0`` ticks (settling) left out."""
    n_runs, n, n_states = nes.shape
    lo, hi = (b / n_runs for b in chi2_bounds(n_states * n_runs))
    lo1, hi1 = (b / n_runs for b in chi2_bounds(n_runs))
    mean_nees = nees[:, k0:].mean(axis=0)
    mean_nes = nes[:, k0:].mean(axis=0)
    return {
        "runs": n_runs,
        "ticks": n - k0,
        "nees_bounds": [lo, hi],
        "nees_mean": float(mean_nees.mean()),
        "nees_in_bounds": float(np.mean((mean_nees >= lo) & (mean_nees <= hi))),
        "state_bounds": [lo1, hi1],
        "state_mean": [float(v) for v in mean_nes.mean(axis=0)],
        "state_in_bounds": [float(np.mean((mean_nes[:, i] >= lo1) & (mean_nes[:, i] <= hi1))) for i in range(n_states)],
        "innovation_lag1": {name: float(np.mean(v)) for name, v in lag1s.items()},
    }


def monte_carlo(n_runs: int = 200, duration_s: float = 20.0, dt_s: float = 0.01, seed: int = 0) -> dict:
    p = ParamSet()
    model = VehicleModel.from_params(p)
    cfg = KfConfig(q_alt=p["KF_Q_ALT"], q_climb=p["KF_Q_CLIMB"], r_alt=p["KF_R"], gate_nis=p["KF_GATE"])
    gps_gate = HeightGate(p["ALT_GPS_NOISE"] ** 2, 1e9)  # no gate: a consistency test keeps every sample
    rng_gate = HeightGate(p["ALT_RNG_NOISE"] ** 2, 1e9)
    probe = AltitudeKF3(model, cfg, q_bias=p["KF_Q_BIAS"])
    F2, B2, Q2, R = probe._discretise(dt_s)
    F, B, Q = np.eye(3), np.zeros(3), np.zeros((3, 3))
    F[:2, :2], B[:2], Q[:2, :2], Q[2, 2] = F2, B2[:, 0], Q2, p["KF_Q_BIAS"] * dt_s
    r_baro = float(R[0, 0])
    n = int(round(duration_s / dt_s))
    k0 = int(round(SETTLE_S / dt_s))
    nees = np.zeros((n_runs, n))
    nes = np.zeros((n_runs, n, 3))
    lag1s = {"baro": [], "gps": [], "rng": []}
    for run in range(n_runs):
        g = np.random.default_rng([seed, run])
        kf = AltitudeKF3(model, cfg, q_bias=p["KF_Q_BIAS"])
        kf.reset(0.0)
        x = g.multivariate_normal(np.zeros(3), kf.P)
        w = g.multivariate_normal(np.zeros(3), Q, size=n)
        u = model.u_hover + 0.05 * g.standard_normal(n)
        innov: dict[str, list] = {"baro": [], "gps": [], "rng": []}
        for k in range(n):
            if k:
                du = kf.equivalent_input(float(u[k]))
                kf.predict(dt_s, float(u[k]))
                x = F @ x + B * du + w[k]
            st = kf.fuse_baro(float(x[0] + x[2] + math.sqrt(r_baro) * g.standard_normal()), r_baro)
            innov["baro"].append(st.innovation_m / math.sqrt(st.innovation_var_m2))
            for name, every, gate in (("gps", GPS_EVERY, gps_gate), ("rng", RNG_EVERY, rng_gate)):
                if k % every == 0:
                    st = kf.fuse_height(float(x[0] + math.sqrt(gate.var_m2) * g.standard_normal()), gate)
                    innov[name].append(st.innovation_m / math.sqrt(st.innovation_var_m2))
            e = x - kf.x
            P = kf.P
            nees[run, k] = float(e @ np.linalg.solve(P, e))
            nes[run, k] = e * e / np.diag(P)
        for name, seq in innov.items():
            arr = np.asarray(seq)
            lag1s[name].append(lag1(arr[len(arr) // 4 :]))
    return summary(nees, nes, k0, lag1s)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Monte-Carlo consistency of the three-state altitude filter.")
    ap.add_argument("--runs", type=int, default=200, help="runs (default %(default)s)")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds per run (default %(default)s)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    print(json.dumps(monte_carlo(args.runs, args.duration, seed=args.seed), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
