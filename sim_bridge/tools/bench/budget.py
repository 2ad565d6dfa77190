"""The per-tick budget: where each lockstep tick's wall time goes, in both processes, and ``--profile``'s summary.

Each process sums the wall time of every part of its lockstep ticks and prints it at exit, per tick: the autopilot
(``vtol-autopilot: loop stats``) the sim link in (read and parse the sensor frame), the core step, the actuator
reply, the .tlog, the vehicle-clock tasks (telemetry and streams, parameters, events, onboard log: each also on its
own), the ground stations' datagrams, the wall-clock tasks, and waiting for the next frame; the sim
(``vtol-sim: summary``) the plant, the sensors and the frame's encoding, the link each way, and waiting for the
reply. The two processes run at once: in lockstep the sim waits while the autopilot steps and the autopilot's
work after its reply overlaps the sim's next tick, so the tick is the longer of the two cycles."""

from __future__ import annotations

import pstats
import statistics
from pathlib import Path

AUTOPILOT_PARTS = ("sim_in", "core", "sim_out", "tlog", "tasks", "tick_other", "gcs_in", "wall_tasks")
AUTOPILOT_PARTS += ("clients", "wait")
SIM_PARTS = ("plant", "sensors", "link_out", "link_in", "wait")
WAITING = {"wait", "<method 'poll' of 'select.epoll' objects>", "<method 'poll' of 'select.poll' objects>"}
PART_NAMES = {
    "sim_in": "sim link in (frame read + parsed)",
    "core": "core step",
    "sim_out": "sim link out (actuator reply)",
    "tlog": ".tlog",
    "tasks": "vehicle-clock tasks",
    "tick_other": "the tick's bookkeeping (clock, statistics)",
    "gcs_in": "ground stations' datagrams",
    "wall_tasks": "wall-clock tasks",
    "clients": "waiting for clients that hold the clock",
    "wait": "waiting (for the sim)",
    "plant": "plant (dynamics, battery, wind)",
    "sensors": "sensors + frame encoding",
    "link_out": "sim link out (sensor frame)",
    "link_in": "sim link in (reply read + parsed)",
}


def median_budget(runs: list[dict]) -> dict[str, dict[str, float]]:
    """The median over runs of each part's µs per tick, for ``autopilot``, ``autopilot_tasks`` and ``sim``."""
    out: dict[str, dict[str, float]] = {}
    for side in ("autopilot", "autopilot_tasks", "sim"):
        parts: dict[str, list[float]] = {}
        for run in runs:
            for name, us in run.get("budget_us", {}).get(side, {}).items():
                parts.setdefault(name, []).append(us)
        out[side] = {name: statistics.median(v) for name, v in parts.items()}
    return out


def budget_lines(budget: dict[str, dict[str, float]], tick_us: float) -> list[str]:
    """The table: each part's µs per tick, beside the measured tick."""
    ap, sim, tasks = budget.get("autopilot", {}), budget.get("sim", {}), budget.get("autopilot_tasks", {})
    if not ap and not sim:
        return []
    lines = [f" per-tick budget (us per lockstep tick, median of runs; the tick was {tick_us:.1f} us):"]
    for side, parts, order in (("autopilot", ap, AUTOPILOT_PARTS), ("sim", sim, SIM_PARTS)):
        names = [n for n in order if n in parts] + sorted(set(parts) - set(order))
        busy = sum(parts[n] for n in names if n != "wait")
        lines.append(f"  {side:<10} busy {busy:6.1f}")
        for n in names:
            lines.append(f"    {PART_NAMES.get(n, n):<38} {parts[n]:7.1f}")
            if side == "autopilot" and n == "tasks":
                for t, us in sorted(tasks.items(), key=lambda kv: -kv[1]):
                    if us >= 0.05 and not t.startswith("wall:"):
                        lines.append(f"      {t:<36} {us:7.1f}")
    return lines


def profile_lines(folder: Path, top: int = 12) -> list[str]:
    """The functions with the most own time in each process's profile (cProfile adds its own overhead: read the
    shares, not the figures)."""
    lines = [
        f" profile (cProfile, the .prof files in {folder}; `python -m pstats <file>` or snakeviz to explore; own time"
        " as a share of the process's, waiting in poll() and the spin left out):"
    ]
    for prof in sorted(folder.glob("*.prof")):
        st = pstats.Stats(str(prof))
        total = st.total_tt or 1.0  # type: ignore[attr-defined]
        rows = sorted(
            (kv for kv in st.stats.items() if kv[0][2] not in WAITING),  # type: ignore[attr-defined]
            key=lambda kv: -kv[1][2],
        )[:top]
        lines.append(f"  {prof.stem}: {total:.2f} s")
        for (path, line, fn), (_cc, ncalls, tottime, _ct, _callers) in rows:
            where = f"{Path(path).name}:{line}({fn})" if line else fn
            lines.append(f"    {100.0 * tottime / total:5.1f} %  {ncalls:>8}  {where}")
    return lines
