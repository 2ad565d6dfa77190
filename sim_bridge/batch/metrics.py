"""Step-response figures of a trace (overshoot, peak climb, settling times, saturation, final error)."""

from __future__ import annotations

import math

import numpy as np


def step_metrics(
    t: np.ndarray,
    alt: np.ndarray,
    climb: np.ndarray,
    target_m: float,
    t0_s: float,
    saturated: np.ndarray | None = None,
    dt_s: float = 0.01,
) -> dict:
    """Step-response figures from ``t0_s`` on: overshoot %, peak climb, times within 2 % / 0.5 %, final error."""
    sel = t >= t0_s
    tt, zz, vv = t[sel] - t0_s, alt[sel], climb[sel]
    start = zz[0]
    span = target_m - start
    overshoot = max(0.0, float(np.max((zz - target_m) * np.sign(span))) / abs(span) * 100.0)

    def settle(frac: float) -> float:
        outside = np.nonzero(np.abs(zz - target_m) > frac * abs(target_m))[0]
        if len(outside) == 0:
            return 0.0
        if outside[-1] == len(zz) - 1:
            return math.inf
        return float(tt[outside[-1] + 1])

    sat_s = 0.0 if saturated is None else float(np.count_nonzero(saturated[sel]) * dt_s)
    return {
        "overshoot_pct": overshoot,
        "peak_climb_mps": float(np.max(vv * np.sign(span))),
        "t_within_2pct_s": settle(0.02),
        "t_within_0p5pct_s": settle(0.005),
        "thrust_saturated_s": sat_s,
        "final_error_m": float(zz[-1] - target_m),
    }
