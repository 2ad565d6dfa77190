"""``vtol-paper``'s "beyond the paper" sections: the paper's barometer-only filter against GPS fusion under baro
drift, and the paper's loop against the shipped disturbance observer in vertical wind.

After 30 s on the ground (GPS warm-up), a 10 m hold for 150 s while the barometer's pressure altitude drifts at
0.02 m/s (weather and temperature): the barometer-only filter (ALT_SRC_GPS 0, the paper's) follows the drift and so
does the vehicle; the three-state filter (:mod:`autopilot.core.fusion`) fusing GPS altitude estimates the drift as
the baro bias and holds the true altitude. Two receivers: a good one (0.3 m sigma, errors correlated over 2 s) and
the sim's default (1.5 m over 30 s), whose own error bounds what any fusion can do. Seeded; the paper's experiments
are untouched by it.

Wind: a 120 s hold at 10 m in 1 m/s sigma Dryden vertical turbulence (``WindConfig`` defaults: L = 20 m carried at
5 m/s), the same seed for both loops: the paper's (ALT_DOB_EN 0) and the shipped one with the disturbance observer
(:mod:`autopilot.core.disturbance`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from autopilot.core.flight import FlightState
from autopilot.core.params import ParamSet
from sim_bridge.batch.closed_loop import ClosedLoop
from sim_bridge.batch.figures import save_figure
from sim_bridge.plant.baro import BaroConfig
from sim_bridge.plant.gps import GpsConfig
from sim_bridge.plant.wind import WindConfig

DRIFT_MPS = 0.02
HOLD_S = 150.0
TARGET_M = 10.0
GROUND_S = 30.0
CASES = (
    ("baro only (paper)", 0, GpsConfig(noise_m=0.3, tau_s=2.0)),
    ("GPS fused, 0.3 m / 2 s receiver", 1, GpsConfig(noise_m=0.3, tau_s=2.0)),
    ("GPS fused, sim default 1.5 m / 30 s receiver", 1, GpsConfig()),
)


def _hold_trace(loop: ClosedLoop, hold_s: float) -> dict:
    """Take off to TARGET_M, settle 5 s, hold ``hold_s``: the hold's trace, its time from 0."""
    loop.arm_and_takeoff(TARGET_M)
    loop.run_until(lambda o: o.state == FlightState.IN_AIR, 30.0)
    loop.run_for(5.0)
    k0 = loop.k
    loop.run_for(hold_s)
    a = {k: v[k0:] for k, v in loop.trace.arrays().items()}
    a["t"] = a["t"] - a["t"][0]
    return a


def drift_experiment(seed: int = 7) -> tuple[list, dict]:
    """(one figures row per case, traces by case label)."""
    rows, traces = [], {}
    for label, gps_on, gps in CASES:
        params = ParamSet({"ALT_SRC_GPS": gps_on, "ALT_GPS_NOISE": gps.noise_m})
        loop = ClosedLoop(params, baro=BaroConfig(drift_mps=DRIFT_MPS), gps=gps, seed=seed)
        loop.run_for(GROUND_S)  # the GPS origin averages the fixes on the ground
        a = _hold_trace(loop, HOLD_S)
        err = a["est_alt"] - a["alt"]
        bias_err = a["est_bias"] - a["baro_drift"]
        rows.append(
            {
                "case": label,
                "alt_error_rms_m": float(np.sqrt(np.mean(err**2))),
                "alt_error_final_m": float(np.mean(err[-100:])),
                "true_alt_final_m": float(np.mean(a["alt"][-100:])),
                "bias_error_rms_m": float(np.sqrt(np.mean(bias_err**2))) if gps_on else None,
            }
        )
        traces[label] = a
    return rows, traces


def markdown(rows: list) -> list[str]:
    lines = [
        "",
        "## Beyond the paper: baro drift, barometer only vs GPS fused",
        "",
        f"Hold at {TARGET_M:g} m for {HOLD_S:g} s, barometer drifting at {DRIFT_MPS} m/s.",
        "",
        "| case | alt error RMS [m] | alt error at the end [m] | true alt at the end [m] | bias error RMS [m] |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        bias = "–" if r["bias_error_rms_m"] is None else f"{r['bias_error_rms_m']:.3f}"
        lines.append(
            f"| {r['case']} | {r['alt_error_rms_m']:.3f} | {r['alt_error_final_m']:+.3f} | "
            f"{r['true_alt_final_m']:.3f} | {bias} |"
        )
    return lines + [""]


def figures(out: Path, traces: dict) -> list[str]:
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for label, a in traces.items():
        ax1.plot(a["t"], a["alt"], label=f"{label}: truth")
        if not np.all(np.isnan(a["est_bias"])):
            ax2.plot(a["t"], a["est_bias"], label=f"{label}: bias estimate")
    first = next(iter(traces.values()))
    ax2.plot(first["t"], first["baro_drift"], "k--", label="true baro drift")
    ax1.axhline(TARGET_M, color="k", lw=0.5)
    ax1.set_ylabel("true altitude [m]")
    ax2.set_ylabel("baro bias [m]")
    ax2.set_xlabel("hold time [s]")
    ax1.legend(fontsize=7)
    ax2.legend(fontsize=7)
    return [save_figure(fig, out, "beyond_drift.png")]


WIND_SIGMA_MPS = 1.0
WIND_HOLD_S = 120.0
WIND_CASES = (("paper loop (ALT_DOB_EN 0)", {"ALT_DOB_EN": 0}), ("shipped (disturbance observer)", {}))


def wind_experiment(seed: int = 7) -> tuple[list, dict]:
    """(one figures row per loop, traces by label): the hold's RMS and worst distance from the target (truth)."""
    rows, traces = [], {}
    for label, params in WIND_CASES:
        loop = ClosedLoop(ParamSet(params), wind=WindConfig(sigma_mps=WIND_SIGMA_MPS), seed=seed)
        a = _hold_trace(loop, WIND_HOLD_S)
        err = a["alt"] - TARGET_M
        rows.append(
            {
                "case": label,
                "wind_sigma_mps": WIND_SIGMA_MPS,
                "hold_rms_m": float(np.sqrt(np.mean(err**2))),
                "hold_max_m": float(np.max(np.abs(err))),
                "est_error_rms_m": float(np.sqrt(np.mean((a["est_alt"] - a["alt"]) ** 2))),
            }
        )
        traces[label] = a
    return rows, traces


def wind_markdown(rows: list) -> list[str]:
    lines = [
        "## Beyond the paper: vertical wind, the paper's loop vs the disturbance observer",
        "",
        f"Hold at {TARGET_M:g} m for {WIND_HOLD_S:g} s in {WIND_SIGMA_MPS:g} m/s sigma Dryden vertical wind.",
        "",
        "| loop | hold RMS [m] | worst [m] | estimate error RMS [m] |",
        "|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['case']} | {r['hold_rms_m']:.3f} | {r['hold_max_m']:.3f} | {r['est_error_rms_m']:.3f} |")
    return lines + [""]


def wind_figures(out: Path, traces: dict, paper_step: dict, shipped_step: dict) -> list[str]:
    """The wind hold of both loops, and the raw 10 m step of both (the observer leaves the paper's profile)."""
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6))
    for label, a in traces.items():
        ax1.plot(a["t"], a["alt"], lw=0.8, label=label)
    ax1.axhline(TARGET_M, color="k", lw=0.5)
    ax1.set_ylabel("true altitude [m]")
    ax1.set_xlabel(f"hold time [s], {WIND_SIGMA_MPS:g} m/s sigma vertical wind")
    ax2.plot(paper_step["t"], paper_step["alt"], label="paper loop")
    ax2.plot(shipped_step["t"], shipped_step["alt"], ls="--", label="shipped (observer)")
    ax2.set_ylabel("altitude [m]")
    ax2.set_xlabel("time since the raw 10 m step [s]")
    for ax in (ax1, ax2):
        ax.grid(True)
        ax.legend(fontsize=7)
    return [save_figure(fig, out, "beyond_wind.png")]
