"""A sweep's PNGs: metric histograms with the criteria drawn, pass/fail scatter over the two most varied inputs,
and the envelope (p5–p95 of altitude against time since takeoff over every run, the worst run drawn)."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)
import numpy as np  # noqa: E402

from sim_bridge.batch.flight_metrics import METRICS  # noqa: E402
from sim_bridge.batch.lean import ENVELOPE_EVERY_S  # noqa: E402

from .spec import Spec  # noqa: E402

DEFAULT_HISTOGRAMS = ("overshoot_pct", "time_to_reach_s", "hold_rms_m", "est_alt_rms_m")


def _values(rows: list[dict], key: str) -> np.ndarray:
    return np.asarray([r[key] for r in rows if r.get(key) is not None and math.isfinite(r[key])], dtype=float)


def histograms(spec: Spec, rows: list[dict], path: Path) -> Path:
    names = list(dict.fromkeys([c.metric for c in spec.criteria if c.metric != "landed_disarmed"]))
    names = names or [m for m in DEFAULT_HISTOGRAMS if len(_values(rows, m))]
    n = max(1, len(names))
    cols = min(3, n)
    rows_n = math.ceil(n / cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(4.2 * cols, 3.2 * rows_n), squeeze=False)
    for ax in axes.flat[len(names) :]:
        ax.set_visible(False)
    for ax, name in zip(axes.flat, names, strict=False):
        x = _values(rows, name)
        ax.hist(x, bins=min(40, max(5, len(x) // 5)), color="tab:blue", alpha=0.8)
        for c in spec.criteria:
            if c.metric == name:
                ax.axvline(c.limit, color="tab:red", lw=1.5, label=f"{c.op} {c.limit:g}")
                ax.legend(loc="upper right", fontsize=8)
        missing = len(rows) - len(x)
        ax.set_title(name + (f" ({missing} runs without it)" if missing else ""), fontsize=9)
        ax.set_xlabel(METRICS[name][0] or "value")
    for row in axes:
        row[0].set_ylabel("runs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def most_varied(spec: Spec, rows: list[dict]) -> list[str]:
    """The inputs with the largest spread relative to their size, most varied first."""

    def spread(key: str) -> float:
        x = _values(rows, key)
        if len(x) < 2:
            return 0.0
        return float(np.std(x) / max(abs(float(np.mean(x))), 1e-9))

    return sorted((v.key for v in spec.drawn if spread(v.key) > 0), key=spread, reverse=True)[:2]


def scatter(spec: Spec, rows: list[dict], path: Path) -> Path | None:
    keys = most_varied(spec, rows)
    if not keys:
        return None
    x_key = keys[0]
    y_key = keys[1] if len(keys) > 1 else next((c.metric for c in spec.criteria), "overshoot_pct")
    fig, ax = plt.subplots(figsize=(6, 4.5))
    groups = (("passed", "tab:green", lambda r: r["passed"]), ("failed", "tab:red", lambda r: not r["passed"]))
    for label, color, sel in groups:
        pts = [(r[x_key], r.get(y_key)) for r in rows if sel(r) and not r["error"] and r.get(y_key) is not None]
        if pts:
            ax.scatter(*zip(*pts, strict=True), s=10, color=color, label=f"{label} ({len(pts)})", alpha=0.7)
    errs = [(r[x_key], r.get(y_key)) for r in rows if r["error"] and r.get(y_key) is not None]
    if errs:
        ax.scatter(*zip(*errs, strict=True), s=18, marker="x", color="k", label=f"errored ({len(errs)})")
    ax.set_xlabel(x_key)
    ax.set_ylabel(y_key)
    title = "pass / fail: " + (", ".join(str(c) for c in spec.criteria) or "no criteria")
    ax.set_title(textwrap.fill(title, 70), fontsize=8)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def worst_run(spec: Spec, rows: list[dict]) -> dict | None:
    """The flown run that misses its first criterion by most (without criteria: the largest overshoot)."""
    flown = [r for r in rows if not r["error"] and r.get("alt_trace_m")]
    if not flown:
        return None
    c = spec.criteria[0] if spec.criteria else None
    metric = c.metric if c else "overshoot_pct"
    sign = -1.0 if c is not None and c.op in (">=", ">") else 1.0

    def badness(r: dict) -> float:
        v = r.get(metric)
        return math.inf if v is None else sign * float(v)

    return max(flown, key=badness)


def envelope(spec: Spec, rows: list[dict], path: Path) -> Path | None:
    traces = [r["alt_trace_m"] for r in rows if not r["error"] and r.get("alt_trace_m")]
    if not traces:
        return None
    n = max(len(t) for t in traces)
    grid = np.full((len(traces), n), np.nan)
    for i, t in enumerate(traces):
        grid[i, : len(t)] = t
    t_s = np.arange(n) * ENVELOPE_EVERY_S
    lo, mid, hi = np.nanpercentile(grid, [5, 50, 95], axis=0)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.fill_between(t_s, lo, hi, color="tab:blue", alpha=0.3, label=f"p5–p95 of {len(traces)} runs")
    ax.plot(t_s, mid, color="tab:blue", lw=1, label="median")
    worst = worst_run(spec, rows)
    if worst is not None:
        w = np.asarray(worst["alt_trace_m"])
        ax.plot(np.arange(len(w)) * ENVELOPE_EVERY_S, w, color="tab:red", lw=1, label=f"worst: run {worst['run']}")
    ax.axhline(spec.scenario.alt_m, color="k", lw=0.8, ls="--", label=f"target {spec.scenario.alt_m:g} m")
    ax.set_xlabel("time since takeoff, s")
    ax.set_ylabel("true altitude, m")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_all(spec: Spec, rows: list[dict], out: Path) -> list[Path]:
    rows = sorted(rows, key=lambda r: r["run"])
    made = [histograms(spec, rows, out / "histograms.png")]
    made += [p for p in (scatter(spec, rows, out / "scatter.png"), envelope(spec, rows, out / "envelope.png")) if p]
    return made
