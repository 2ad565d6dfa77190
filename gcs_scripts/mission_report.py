"""Per-item figures of a mission flown, from a .tlog (``vtol-gcs analyze`` and ``plot``).

For each MISSION_ITEM_REACHED (tlog time = vehicle time): the item's target altitude above home (from the
MISSION_ITEM_INT of the last transfer before it in the log, upload or download; GLOBAL frames converted by home's
altitude; without it, the controller's reference at that instant; none for an item without an altitude, as
DO_JUMP), the estimate and the truth at that instant and their error, and the hold: from REACHED(k) until
MISSION_CURRENT first names another item (the vehicle sends it on change), against the hold the item asked for
(WAYPOINT / LOITER_TIME / CONDITION_DELAY param1).
"""

from __future__ import annotations

import math

import numpy as np

from .logread import FlightLog
from .mission_files import command_name
from .mission_flight import HOLD_ITEMS, target_alt_m
from .mission_protocol import item_from_message

EXACT_S = 1e-4  # a sample this close to the reached instant is the vehicle's value in that tick


def _at(log: FlightLog, series: str, t: float) -> float:
    if not log.has(series):
        return math.nan
    s = log[series]
    return float(np.interp(t, s["t"], s["alt"]))


def _estimate(log: FlightLog, t: float) -> tuple[float, float]:
    """(estimate at ``t``, its uncertainty from interpolation: 0 when a sample is in that tick, else half the step
    between the samples around ``t``). LOCAL_POSITION_NED streams at its rate, not every tick, unless a ground
    station asks for it at the tick rate (the tests do)."""
    if not log.has("est"):
        return math.nan, math.nan
    s = log["est"]
    i = int(np.searchsorted(s["t"], t))
    for k in (i - 1, i):
        if 0 <= k < len(s["t"]) and abs(s["t"][k] - t) <= EXACT_S:
            return float(s["alt"][k]), 0.0
    if 0 < i < len(s["t"]):
        return _at(log, "est", t), abs(float(s["alt"][i] - s["alt"][i - 1])) / 2.0
    return _at(log, "est", t), math.nan


def mission_report(log: FlightLog) -> dict | None:
    """None when the log holds no MISSION_ITEM_REACHED."""
    m = log.mission
    if not m.reached:
        return None
    rows = []
    for t, seq in m.reached:
        items = {k: item_from_message(msg) for k, msg in m.items_at(t).items()}
        home_z = items[0].z if 0 in items else 0.0
        item = items.get(seq)
        if item is None:  # the transfer is not in the log: the controller's target then
            target, source = _at(log, "ref", t), "reference"
        else:
            target, source = target_alt_m(item, home_z), "item"
        if target is None:  # an item without an altitude (DO_JUMP, CONDITION_DELAY, DO_CHANGE_SPEED)
            target, source = math.nan, "none"
        (est, est_unc), truth = _estimate(log, t), _at(log, "truth", t)
        # moving past k within this mission: a later upload's or clear's current item is not the end of k's hold
        upto = next((tt for tt in m.replaced_t if tt > t), math.inf)
        moved = next((tc for tc, s, _n, _st in m.current if t <= tc < upto and s != seq), None)
        asked = float(item.param1) if item is not None and item.command in HOLD_ITEMS else None
        rows.append(
            {
                "seq": seq,
                "command": command_name(item.command) if item is not None else "?",
                "reached_at_s": t,
                "target_alt_m": target,
                "target_from": source,
                "est_alt_m": est,
                "true_alt_m": truth,
                "est_err_m": est - target,
                "est_interp_m": est_unc,
                "true_err_m": truth - target,
                "hold_asked_s": asked,
                "hold_s": (moved - t) if moved is not None else None,
            }
        )
    return {"transfers": len(m.transfers), "reached": rows, "current_changes": len(m.current)}


def _f(value, spec: str) -> str:
    """``value`` in ``spec`` (e.g. ``+7.3f``); a dash as wide for a missing one."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        width = "".join(ch for ch in spec.split(".")[0] if ch.isdigit())
        return "–".rjust(int(width or 0))
    return f"{value:{spec}}"


def report_table(report: dict, checks: list[dict] | None = None) -> str:
    """The per-item table; with ``checks`` (:func:`mission_checks`), each item's verdict and the failed rows."""
    verdicts: dict[int, bool] = {}
    for c in checks or []:
        if c["name"].startswith("item"):
            k = int(c["name"][4:].split("_")[0])
            verdicts[k] = verdicts.get(k, True) and c["ok"]
    head = (
        f"{'item':>4}  {'command':<27} {'reached s':>9} {'target m':>8} {'est m':>7} {'err m':>7} "
        f"{'truth err':>9} {'hold s':>7} {'asked s':>7}" + ("  result" if checks is not None else "")
    )
    lines = ["mission items reached (MISSION_ITEM_REACHED, vehicle time; ~ estimate interpolated):", head]
    lines.append("-" * len(head))
    for r in report["reached"]:
        lines.append(
            f"{r['seq']:>4}  {r['command']:<27} {_f(r['reached_at_s'], '9.2f')} {_f(r['target_alt_m'], '8.2f')} "
            f"{_f(r['est_alt_m'], '7.2f')}{'~' if r['est_interp_m'] else ' '}{_f(r['est_err_m'], '+7.3f')} "
            f"{_f(r['true_err_m'], '+9.3f')} "
            f"{_f(r['hold_s'], '7.2f')} {_f(r['hold_asked_s'], '7.1f')}"
            + (f"  {'ok' if verdicts.get(r['seq'], True) else 'FAIL'}" if checks is not None else "")
        )
    for c in checks or []:
        if not c["ok"] and (c["name"].startswith("item") or c["name"] == "WP_ALT_ACC"):
            lines.append(f"FAIL {c['name']}: {_f(c['value'], '.3f')} (limit {c['limit']} {c['unit']})".rstrip())
    return "\n".join(lines)


def mission_checks(report: dict | None, wp_alt_acc_m: float, tick_s: float) -> list[dict]:
    """Rows in :func:`analyze.check`'s shape: each reached event within ``wp_alt_acc_m`` of its target on the
    estimate (what the vehicle judges "reached" on; the truth's error is in the table), each hold asked for
    honoured within a tick."""

    def row(name, value, limit, ok, unit=""):
        return {"name": name, "value": value, "limit": limit, "unit": unit, "ok": bool(ok)}

    if report is None:
        return [row("mission_items_reached", 0, "≥ 1", False)]
    rows = []
    if not math.isfinite(wp_alt_acc_m):
        rows.append(row("WP_ALT_ACC", None, "in the log", False))
    for r in report["reached"]:
        k = r["seq"]
        err = r["est_err_m"]
        if math.isfinite(wp_alt_acc_m) and r["target_from"] != "none":
            # an interpolated estimate is uncertain by up to half the step between its samples
            limit = wp_alt_acc_m + (r["est_interp_m"] if math.isfinite(r["est_interp_m"]) else 0.0)
            rows.append(row(f"item{k}_est_err_m", err, limit, math.isfinite(err) and abs(err) <= limit, "m"))
        if r["hold_asked_s"]:
            held = r["hold_s"]
            ok = held is not None and abs(held - r["hold_asked_s"]) <= tick_s + 1e-6
            rows.append(row(f"item{k}_hold_s", held, r["hold_asked_s"], ok, "s"))
    return rows
