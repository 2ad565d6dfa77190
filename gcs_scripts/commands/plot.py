"""``vtol-gcs plot LOG``: a PNG of a flight from its .tlog, in the spirit of the paper's figures.

Four panels on one vehicle-time axis: altitude (estimate, reference, target, truth), climb rate (estimate vs
truth, and the reference), thrust T = k_u·u² with the motor command u (and the hover thrust and the limit),
and the raw barometric altitude against the estimate. The flight phases (takeoff, in the air, landing) shade
every panel; with the step's analysis the hold window is marked too.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .. import cli_support
from ..cli_support import Context, GcsError, Result, read_tlog_or_fail
from ..logread import G_MPS2, FlightLog, mavlink

NAME = "plot"
HELP = (
    "figures from a .tlog: altitude vs reference and truth, climb estimate vs truth, thrust and u, raw baro vs estimate"
)

PHASES = {
    mavlink.MAV_LANDED_STATE_TAKEOFF: ("takeoff", "#fde9c9"),
    mavlink.MAV_LANDED_STATE_IN_AIR: ("in the air", "#e3f0e3"),
    mavlink.MAV_LANDED_STATE_LANDING: ("landing", "#e6e6f5"),
}


def add_arguments(ap) -> None:
    ap.add_argument("log", type=Path, metavar="LOG", help="a .tlog written by the vtol-sitl autopilot")
    ap.add_argument("-o", "--out", type=Path, default=None, help="PNG to write (default: LOG with .png)")
    ap.add_argument("--title", default=None, help="figure title (default: the log's file name)")
    cli_support.add_json_option(ap)


def _phases(log: FlightLog) -> list[tuple[float, float, int]]:
    if not log.has("landed"):
        return []
    t, s = log["landed"]["t"], log["landed"]["state"].astype(int)
    spans, start = [], 0
    for i in range(1, len(t) + 1):
        if i == len(t) or s[i] != s[start]:
            end = t[i] if i < len(t) else t[-1]
            if s[start] in PHASES:
                spans.append((float(t[start]), float(end), int(s[start])))
            start = i
    return spans


class _Panels:
    """What the four panels share: the log, its phase spans (shaded on every panel) and what was drawn."""

    def __init__(self, log: FlightLog) -> None:
        self.log = log
        self.drawn: dict[str, list[str]] = {}
        self.phase_spans = _phases(log)

    def shade(self, ax) -> None:
        for t0, t1, state in self.phase_spans:
            ax.axvspan(t0, t1, color=PHASES[state][1], zorder=0, lw=0)

    def curve(self, ax, panel: str, series: str, key: str, label: str, **kw) -> None:
        if self.log.has(series):
            s = self.log[series]
            ax.plot(s["t"], s[key], label=label, **kw)
            self.drawn.setdefault(panel, []).append(label)


def _altitude_panel(p: _Panels, ax, metrics: dict | None) -> None:
    p.shade(ax)
    p.curve(ax, "altitude", "truth", "alt", "truth (SIM_STATE)", color="k", lw=2.2, alpha=0.35)
    p.curve(ax, "altitude", "ref", "alt", "reference (POSITION_TARGET)", color="tab:orange", lw=1.3, ls="--")
    p.curve(ax, "altitude", "est", "alt", "estimate (LOCAL_POSITION_NED)", color="tab:blue", lw=1.1)
    if metrics:
        ax.axhline(
            metrics["target_alt_m"], color="tab:red", lw=0.8, ls=":", label=f"target {metrics['target_alt_m']:g} m"
        )
        p.drawn["altitude"].append("target")
        if metrics.get("settling_time_s") is not None:
            h0 = metrics["takeoff_at_s"] + metrics["settling_time_s"]
            ax.axvspan(
                h0,
                h0 + metrics["hold_s"],
                ymin=0,
                ymax=1,
                facecolor="none",
                edgecolor="tab:red",
                hatch="//",
                alpha=0.25,
                lw=0,
                label=f"hold ({metrics['hold_s']:.1f} s)",
            )
    if p.log.mission.reached:
        _mission_marks(p, ax)
    ax.set_ylabel("altitude above home [m]")
    ax.set_title("Altitude: estimate vs reference and truth")


def _mission_marks(p: _Panels, ax) -> None:
    """A marker at each mission item reached, its number above (items within a second share one label)."""
    log = p.log
    t_r = [t for t, _s in log.mission.reached]
    alt_r = [float(np.interp(t, log["est"]["t"], log["est"]["alt"])) if log.has("est") else 0.0 for t in t_r]
    ax.plot(t_r, alt_r, "v", color="tab:purple", ms=7, label="mission item reached", zorder=5)
    labels: list[list] = []  # items reached within a second share one label ("4,5")
    for t, a, (_t, seq) in zip(t_r, alt_r, log.mission.reached, strict=True):
        if labels and t - labels[-1][0] < 1.0:
            labels[-1][2].append(str(seq))
        else:
            labels.append([t, a, [str(seq)]])
    for t, a, seqs in labels:
        ax.annotate(",".join(seqs), (t, a), textcoords="offset points", xytext=(0, 7), ha="center", fontsize=8)
    p.drawn.setdefault("altitude", []).append("mission items reached")


def _climb_panel(p: _Panels, ax) -> None:
    p.shade(ax)
    p.curve(ax, "climb", "truth", "climb", "truth (SIM_STATE)", color="k", lw=2.2, alpha=0.35)
    p.curve(ax, "climb", "ref", "climb", "reference climb rate", color="tab:orange", lw=1.2, ls="--")
    p.curve(ax, "climb", "est", "climb", "estimate (Kalman filter)", color="tab:blue", lw=1.0)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("climb rate [m/s] (up +)")
    ax.set_title("Vertical velocity: estimate vs truth")


def _thrust_panel(p: _Panels, ax) -> None:
    p.shade(ax)
    log = p.log
    ku, mass, gmax = log.param("VEH_KU"), log.param("VEH_MASS"), log.param("THR_MAX_G")
    if log.has("u"):
        u = log["u"]
        ax.plot(u["t"], ku * np.square(u["u"]), color="tab:green", lw=1.1, label=f"thrust T = k_u·u² (k_u = {ku:g} N)")
        p.drawn.setdefault("thrust", []).append("thrust")
        ax.axhline(mass * G_MPS2, color="tab:green", lw=0.8, ls=":", label=f"hover thrust m·g = {mass * G_MPS2:.1f} N")
        t_max = gmax * mass * G_MPS2
        ax.axhline(t_max, color="tab:red", lw=0.8, ls=":", label=f"thrust limit {gmax:g}·m·g = {t_max:.1f} N")
        ax2 = ax.twinx()
        ax2.plot(u["t"], u["u"], color="tab:purple", lw=0.9, alpha=0.8, label="motor command u (right axis)")
        p.drawn["thrust"].append("u")
        ax2.set_ylabel("motor command u [-]", color="tab:purple")
        ax2.tick_params(axis="y", colors="tab:purple")
        # Both axes end just above their limit: T_max on the left, u_max = sqrt(T_max / k_u) on the right.
        ax.set_ylim(0.0, 1.08 * t_max)
        ax2.set_ylim(0.0, 1.08 * float(np.sqrt(t_max / ku)))
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, loc="upper right", fontsize=8, framealpha=0.9)
    ax.set_ylabel("thrust [N]", color="tab:green")
    ax.set_title("Thrust and motor command u (HIL_ACTUATOR_CONTROLS)")


def _baro_panel(p: _Panels, ax) -> None:
    p.shade(ax)
    p.curve(
        ax,
        "baro",
        "baro",
        "alt",
        "raw barometric altitude (ALTITUDE.altitude_monotonic)",
        color="tab:gray",
        lw=0.6,
        marker=".",
        ms=1.5,
        alpha=0.7,
    )
    p.curve(ax, "baro", "est", "alt", "estimate (Kalman filter)", color="tab:blue", lw=1.1)
    p.curve(ax, "baro", "truth", "alt", "truth (SIM_STATE)", color="k", lw=0.8, ls="--", alpha=0.6)
    ax.set_ylabel("altitude above home [m]")
    ax.set_xlabel("vehicle time [s]")
    ax.set_title("Barometer: raw altitude vs estimate")


def _legends(p: _Panels, axes) -> None:
    """Phase legend entries on the first panel, then every legend (the thrust panel has its own)."""
    from matplotlib.patches import Patch

    seen = sorted({s for _a, _b, s in p.phase_spans})
    for i, ax in enumerate(axes):
        ax.grid(True, alpha=0.3)
        if i == 2:
            continue
        handles, labels = ax.get_legend_handles_labels()
        if i == 0:
            handles += [Patch(color=PHASES[s][1], label=f"phase: {PHASES[s][0]} (landed state)") for s in seen]
        ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.9)


def _heading(log: FlightLog, title: str | None, metrics: dict | None) -> str:
    """The figure's title: ``title`` or the log's name, with the step's headline figures under it."""
    head = title or log.path.name
    if metrics:
        bits = [
            f"{k} {cli_support.fmt(metrics.get(v), s, u)}"
            for k, v, s, u in (
                ("reach", "time_to_reach_s", ".1f", "s"),
                ("overshoot", "overshoot_pct", ".2f", "%"),
                ("hold RMS", "hold_rms_m", ".3f", "m"),
                ("est RMS", "est_alt_rms_m", ".3f", "m"),
                ("touchdown", "touchdown_speed_mps", ".2f", "m/s"),
            )
        ]
        head += "\n" + ", ".join(bits)
    return head


def plot_log(log: FlightLog, out: Path, title: str | None = None, metrics: dict | None = None) -> dict:
    """Write the PNG; returns what it drew (panels and their curves)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(11, 13), sharex=True, constrained_layout=True)
    panels = _Panels(log)
    _altitude_panel(panels, axes[0], metrics)
    _climb_panel(panels, axes[1])
    _thrust_panel(panels, axes[2])
    _baro_panel(panels, axes[3])
    _legends(panels, axes)
    t_lo, t_hi = log.t_span
    axes[-1].set_xlim(t_lo, t_hi)
    fig.suptitle(_heading(log, title, metrics), fontsize=11)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return {"png": str(out), "panels": panels.drawn, "t_span_s": [t_lo, t_hi]}


def run(ctx: Context) -> Result:
    a = ctx.args
    log = read_tlog_or_fail(a.log)
    metrics = None
    try:
        from .analyze import analyze

        metrics = analyze(log)
    except GcsError:
        pass  # a log without a takeoff still plots, just without the target and hold marks
    out = a.out or a.log.with_suffix(".png")
    data = plot_log(log, out, a.title, metrics)
    return Result(data, f"wrote {out} ({', '.join(data['panels'])})")


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
