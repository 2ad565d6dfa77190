"""Study 2: is every parameter's declared range flyable? (``python -m sim_bridge.sweep.ranges_study --out DIR``)

For each parameter the takeoff-hold-land flight can exercise, the demo's flight (take off to 10 m, hold, land) is
flown over a grid of its min … max, the other parameters at their defaults, against the demo's criteria. A vehicle
must hold its altitude, not only reach it: each point is flown with a 1 N gust for 1 s at 7 s (in the hold), up and
down, with the shaped reference and with the paper's raw step (ALT_REF_ENABLE 1 and 0, the two shipped profiles),
``REPEAT`` seeds each; the hold lasts 10 s, time for the default gains to recover. The flyable range is the
interval around the default where every run passes; where an end of the declared range fails, the boundary is found
by bisection (noise makes it good to a few %: the table rounds it inwards). A model parameter (VEH_MASS, VEH_KU,
VEH_DRAG) describes the vehicle, so the simulated vehicle takes the same value (``same_as``): the question is
whether such a vehicle, truly described, flies; they are flown without the gust (a force in newtons is a different
push for each mass and drag). Writes ``ranges.md``, ``ranges.json`` and ``ranges.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from autopilot.core.params import PARAMS, SPECS

from .runner import open_client, run_sweep
from .spec import parse

REPEAT = 2
POINTS = 13
BISECT_STEPS = 7
FLIGHT = {"scenario": {"alt_m": 10.0, "hold_s": 10.0}}
GUST = {"sim.gust_at": 7.0, "sim.gust_for": 1.0}
GUST_N = [-1.0, 1.0]
REFERENCE = [0.0, 1.0]  # ALT_REF_ENABLE: the paper's raw step and the shaped reference
DEMO_CRITERIA = {  # gcs_scripts/commands/analyze.py Criteria, what `vtol-gcs demo` checks
    "time_to_reach_s": "<= 20",
    "overshoot_pct": "<= 5",
    "hold_rms_m": "<= 0.2",
    "est_alt_rms_m": "<= 0.2",
    "touchdown_speed_mps": "<= 1",
    "landed_disarmed": ">= 1",
}
MODEL_LINK = {"VEH_MASS": "sim.mass", "VEH_KU": "sim.ku", "VEH_DRAG": "sim.drag"}
HOVER_WHY = (
    "acts only while the estimator predicts from an accelerometer, and the lean loop has none "
    "(tests/closed_loop/test_hover_learning.py flies it; ArduCopter's range, what its learning is kept to)"
)
FENCE_WHY = "the fence acts only with FENCE_ENABLE 1 (flown) and a breach: tests/closed_loop/test_fence.py"
NOT_FLOWN = {
    "ALT_MAX": "a limit on targets: below the takeoff altitude the takeoff is refused, as it should be",
    "TKOFF_ALT": "the flight's takeoff gives its altitude",
    "RTL_ALT": "RTL is not flown by takeoff-hold-land",
    "RTL_LOIT_TIME": "RTL is not flown by takeoff-hold-land",
    "FS_GCS_ENABLE": "no ground station in the closed loop (the GCS failsafe has its SITL tests)",
    "FS_GCS_TIMEOUT": "no ground station in the closed loop (the GCS failsafe has its SITL tests)",
    "ARMING_GPS": "no GPS receiver in the lean loop",
    "BATT_CAPACITY": "no battery in the lean loop",
    "BATT_LOW_MAH": "no battery in the lean loop",
    "BATT_LOW_VOLT": "no battery in the lean loop",
    "BATT_LOW_TIMER": "no battery in the lean loop",
    "BATT_FS_LOW_ACT": "no battery in the lean loop",
    "FENCE_TYPE": FENCE_WHY,
    "FENCE_ALT_MAX": FENCE_WHY,
    "FENCE_ALT_MIN": FENCE_WHY,
    "FENCE_MARGIN": FENCE_WHY,
    "FENCE_ACTION": FENCE_WHY,
    "MOT_HOVER_LEARN": HOVER_WHY,
    "MOT_THST_HOVER": HOVER_WHY,
}

# Flown, found narrower, and kept wider on purpose (autopilot/core/params.py says so too)
KEPT: dict[str, str] = {}  # none: KF_R and LAND_SPEED were narrowed too (autopilot/core/params.py)


def grid(name: str) -> list[float]:
    s = SPECS[name]
    if s.integer:
        pts = np.unique(np.round(np.linspace(s.min, s.max, min(POINTS, int(s.max - s.min) + 1))))
    elif s.min > 0 and s.max / s.min >= 100:
        pts = np.geomspace(s.min, s.max, POINTS)
    else:
        pts = np.linspace(s.min, s.max, POINTS)
    return sorted({float(x) for x in pts} | {float(s.default)})


class Flyer:
    """Flies points of one parameter on a shared client; a point flies when all its ``REPEAT`` runs pass."""

    def __init__(self, client, out: Path) -> None:
        self.client, self.out, self.sweeps = client, out, 0

    def fly(self, name: str, values: list[float]) -> dict[float, bool]:
        vary: dict = {f"param.{name}": {"values": values}}
        if name in MODEL_LINK:
            vary = {MODEL_LINK[name]: {"values": values}, f"param.{name}": {"same_as": MODEL_LINK[name]}}
        vary["sim.gust_n"] = {"values": [0.0] if name in MODEL_LINK else GUST_N}
        if name != "ALT_REF_ENABLE":
            vary["param.ALT_REF_ENABLE"] = {"values": REFERENCE}
        doc = {
            "sweep": {"scenario": "land", "repeat": REPEAT, "seed": 1},
            **FLIGHT,
            "vary": vary,
            "fixed": GUST,
            "criteria": DEMO_CRITERIA,
        }
        self.sweeps += 1
        res = run_sweep(parse(doc), self.out / name / f"sweep-{self.sweeps}", progress=False, client=self.client)
        key = MODEL_LINK.get(name, f"param.{name}")
        ok: dict[float, bool] = {}
        for r in res.rows:
            ok[r[key]] = ok.get(r[key], True) and bool(r["passed"])
        return ok


def _bisect(flyer: Flyer, name: str, good: float, bad: float) -> float:
    """The last flyable value between ``good`` (flies) and ``bad`` (does not), to BISECT_STEPS halvings."""
    s = SPECS[name]
    log = good > 0 and bad > 0 and max(good, bad) / min(good, bad) >= 100
    for _ in range(BISECT_STEPS):
        mid = math.sqrt(good * bad) if log else 0.5 * (good + bad)
        if s.integer:
            mid = float(round(mid))
            if mid in (good, bad):
                break
        if flyer.fly(name, [mid])[mid]:
            good = mid
        else:
            bad = mid
    return good


def study(name: str, flyer: Flyer) -> dict:
    s = SPECS[name]
    pts = grid(name)
    ok = flyer.fly(name, pts)
    i0 = pts.index(float(s.default))
    lo_i = i0
    while lo_i > 0 and ok[pts[lo_i - 1]]:
        lo_i -= 1
    hi_i = i0
    while hi_i < len(pts) - 1 and ok[pts[hi_i + 1]]:
        hi_i += 1
    lo = pts[lo_i] if lo_i == 0 else _bisect(flyer, name, pts[lo_i], pts[lo_i - 1])
    hi = pts[hi_i] if hi_i == len(pts) - 1 else _bisect(flyer, name, pts[hi_i], pts[hi_i + 1])
    return {
        "name": name,
        "unit": s.unit,
        "declared": [s.min, s.max],
        "default": s.default,
        "default_flies": ok[float(s.default)],
        "flyable": [lo, hi],
        "whole_range_flies": lo == s.min and hi == s.max,
        "grid": [[x, ok[x]] for x in pts],
    }


def _markdown(results: list[dict]) -> str:
    rows = ["| parameter | declared range | flyable (found) | verdict |", "|---|---|---|---|"]
    for r in results:
        if "skipped" in r:
            rows.append(
                f"| `{r['name']}` | {r['declared'][0]:g} … {r['declared'][1]:g} | – | not flown: {r['skipped']} |"
            )
            continue
        verdict = "whole range flies" if r["whole_range_flies"] else "narrow"
        lo, hi = r["flyable"]
        declared = f"{r['declared'][0]:g} … {r['declared'][1]:g} {r['unit']}"
        rows.append(f"| `{r['name']}` | {declared} | {lo:.4g} … {hi:.4g} | {verdict} |")
    return "\n".join(rows) + "\n"


def _plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    flown = [r for r in results if "grid" in r]
    fig, ax = plt.subplots(figsize=(8, 0.32 * len(flown) + 1.2))
    for i, r in enumerate(flown):
        lo, hi = r["declared"]
        log = lo > 0 and hi / lo >= 100  # placed as the grid was drawn: log-spaced over wide ranges
        for x, ok in r["grid"]:
            f = math.log(x / lo) / math.log(hi / lo) if log else (x - lo) / (hi - lo) if hi > lo else 0.5
            ax.plot(f, i, "o", ms=4, color="tab:green" if ok else "tab:red")
    ax.set_yticks(range(len(flown)), [r["name"] for r in flown], fontsize=8)
    ax.set_xlabel("place in the range (0 = min, 1 = max; log over wide ranges): green flies, red misses the criteria")
    ax.set_xlim(-0.05, 1.05)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim_bridge.sweep.ranges_study", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("build/sweep/ranges"))
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--only", nargs="*", default=None, help="these parameters only")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    client, cluster = open_client(args.workers, None)
    results = []
    try:
        flyer = Flyer(client, args.out)
        for p in PARAMS:
            if args.only and p.name not in args.only:
                continue
            if p.name in NOT_FLOWN:
                results.append({"name": p.name, "declared": [p.min, p.max], "skipped": NOT_FLOWN[p.name]})
                continue
            r = study(p.name, flyer)
            results.append(r)
            print(f"{p.name}: declared {p.min:g} … {p.max:g}, flyable {r['flyable'][0]:.4g} … {r['flyable'][1]:.4g}")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    (args.out / "ranges.json").write_text(json.dumps(results, indent=1) + "\n")
    (args.out / "ranges.md").write_text(_markdown(results))
    _plot(results, args.out / "ranges.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
