"""``vtol-gcs analyze LOG``: step-response, hold, estimator and touchdown figures of a flight from its .tlog.

The step is the first takeoff: it starts when the vehicle accepted NAV_TAKEOFF (its COMMAND_ACK, or its
"Takeoff to X m" STATUSTEXT for scripted flights) and ends at the next command that changes the altitude
target (land, mode change, altitude change), when a mission moves on to its next item, or at the end of the
log. The target is what the vehicle said it took off to (``--target`` overrides). Altitudes are the simulator's
truth (SIM_STATE) when the log has it, otherwise the estimate.

- rise time: 10 % → 90 % of the step; time to reach: takeoff → first inside the band (±``--band`` % of the step)
- overshoot: the highest point beyond the target, % of the step
- settling time: takeoff → inside the band for the rest of the step; the hold is from then to the step's end,
  and hold RMS / max are of (altitude − target) over it
- estimator RMS: estimate (LOCAL_POSITION_NED) − truth, altitude and climb rate, from takeoff to before touchdown
- touchdown speed: the true sink rate at the last instant in the air (or the estimate's, without truth)
- a mission flown: per item reached, its target, the altitude error then and the hold (:mod:`..mission_report`)

``--check`` also applies the pass criteria (exit 1 if one fails); the demo applies the same ones.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import cli_support
from ..cli_support import Context, GcsError, Result, read_tlog_or_fail
from ..logread import G_MPS2, FlightLog, mavlink
from ..mission_report import mission_report, report_table

NAME = "analyze"
HELP = "rise time, overshoot, settling, hold RMS, estimator RMS and touchdown speed of a flight's .tlog"

GROUND_EPS_M = 1e-3  # the plant holds z = 0 on the ground exactly; anything above is in the air
TAKEOFF_TEXT = re.compile(r"Takeoff to ([-+0-9.]+) m")
END_COMMANDS = (
    mavlink.MAV_CMD_NAV_LAND,
    mavlink.MAV_CMD_DO_CHANGE_ALTITUDE,
    mavlink.MAV_CMD_DO_REPOSITION,
    mavlink.MAV_CMD_DO_SET_MODE,
)


@dataclass(frozen=True)
class Criteria:
    """What a good flight meets (the paper's Fig. 13: no overshoot, close to 10 m by 10-12 s, settled by 20 s)."""

    max_time_to_reach_s: float = 20.0
    max_overshoot_pct: float = 5.0
    max_hold_rms_m: float = 0.2
    max_est_alt_rms_m: float = 0.2
    max_touchdown_mps: float = 1.0
    min_hold_s: float = 0.0
    require_landed: bool = True


def add_arguments(ap) -> None:
    ap.add_argument("log", type=Path, metavar="LOG", help="a .tlog written by the vtol-sitl autopilot")
    ap.add_argument(
        "--target", type=cli_support.finite_float, default=None, help="altitude target, m (default: from the log)"
    )
    ap.add_argument(
        "--band", type=cli_support.positive_float, default=2.0, help="settling band, %% of the step (default 2)"
    )
    ap.add_argument("--check", action="store_true", help="apply the pass criteria: exit 1 if the flight misses one")
    ap.add_argument("--min-hold", type=float, default=0.0, help="with --check: shortest acceptable hold, s (default 0)")
    cli_support.add_json_option(ap)


# -- the step ---------------------------------------------------------------------------------------------
def find_takeoff(log: FlightLog, target: float | None = None) -> tuple[float, float, str]:
    """(takeoff time, target altitude, how they were found)."""
    cmd = next(
        (
            c
            for c in log.commands
            if c.command == mavlink.MAV_CMD_NAV_TAKEOFF and c.result == mavlink.MAV_RESULT_ACCEPTED
        ),
        None,
    )
    t0 = None
    how = ""
    if cmd is not None:
        t0, how = (cmd.ack_t if math.isfinite(cmd.ack_t) else cmd.t), "NAV_TAKEOFF accepted"
    text = next(((t, m) for t, s in log.texts if (m := TAKEOFF_TEXT.search(s)) and (t0 is None or t >= t0 - 0.5)), None)
    if t0 is None and text is not None:
        t0, how = text[0], "STATUSTEXT"
    if t0 is None and log.has("landed"):
        ld = log["landed"]
        idx = np.flatnonzero(ld["state"] == mavlink.MAV_LANDED_STATE_TAKEOFF)
        if len(idx):
            t0, how = float(ld["t"][idx[0]]), "landed state TAKEOFF"
    if t0 is None:
        raise GcsError(f"{log.path}: no takeoff in this log (no accepted NAV_TAKEOFF, no 'Takeoff to' text)")
    if target is not None:
        return t0, target, how + ", --target"
    if text is not None:
        return t0, float(text[1].group(1)), how
    if cmd is not None and math.isfinite(cmd.params[6]) and cmd.params[6] != 0.0:
        return t0, float(cmd.params[6]), how
    return t0, log.param("TKOFF_ALT"), how + ", TKOFF_ALT"


def find_step_end(log: FlightLog, t0: float) -> float:
    ends = [
        c.ack_t
        for c in log.commands
        if c.command in END_COMMANDS
        and c.result == mavlink.MAV_RESULT_ACCEPTED
        and math.isfinite(c.ack_t)
        and c.ack_t > t0
    ]
    ends += [t for t, s in log.texts if t > t0 and (s.startswith("Mode ") or "Takeoff timed out" in s)]
    # in a mission, the takeoff item ends when the current item moves on (MISSION_CURRENT)
    seqs = log.mission.current
    ends += [row[0] for prev, row in zip(seqs[:-1], seqs[1:], strict=True) if row[0] > t0 and row[1] != prev[1]]
    return min(ends) if ends else log.t_span[1]


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if len(idx) else None


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan


def analyze(log: FlightLog, target: float | None = None, band_pct: float = 2.0) -> dict:
    t0, target_m, how = find_takeoff(log, target)
    t_end = find_step_end(log, t0)
    use_truth = log.has("truth")
    src = log["truth"] if use_truth else log["est"]
    if len(src["t"]) < 2:
        raise GcsError(f"{log.path}: no altitude samples (neither SIM_STATE nor LOCAL_POSITION_NED)")
    m: dict = {
        "log": str(log.path),
        "source": "truth" if use_truth else "estimate",
        "takeoff_found_by": how,
        "target_alt_m": target_m,
        "takeoff_at_s": t0,
        "step_end_s": t_end,
    }
    m.update(_step_figures(log, src, t0, t_end, target_m, band_pct))
    td = _touchdown(log, src, use_truth, t_end)
    m["touchdown_at_s"], m["touchdown_speed_mps"] = td if td else (None, None)
    m["flight_time_s"] = td[0] - t0 if td else None
    m.update(_estimator_figures(log, src if use_truth else None, t0, td))
    m.update(_thrust_figures(log))
    m["landed_disarmed"] = _landed_disarmed(log, t_end)
    return m


def _step_figures(log: FlightLog, src: dict, t0: float, t_end: float, target_m: float, band_pct: float) -> dict:
    """Rise, reach, overshoot, settling and hold of the step from ``t0`` to ``t_end`` (the altitude ``src``)."""
    t, z = src["t"], src["alt"]
    sel = (t >= t0) & (t <= t_end)
    tt, zz = t[sel], z[sel]
    if len(tt) < 2:
        raise GcsError(f"{log.path}: the step from {t0:.2f} s to {t_end:.2f} s holds no altitude samples")
    z0 = float(np.interp(t0, t, z))
    step = target_m - z0
    sign = 1.0 if step >= 0 else -1.0
    frac = (zz - z0) / step if step != 0 else np.ones_like(zz)
    i10, i90 = _first(frac >= 0.1), _first(frac >= 0.9)
    band_m = band_pct / 100.0 * abs(step)
    inside = np.abs(zz - target_m) <= band_m
    i_reach = _first(inside)
    beyond = (zz - target_m) * sign
    settle_t = None
    if inside[-1]:
        outside = np.flatnonzero(~inside)
        settle_t = float(tt[outside[-1] + 1]) if len(outside) else float(tt[0])
    m = {
        "band_m": band_m,
        "rise_time_s": float(tt[i90] - tt[i10]) if i10 is not None and i90 is not None else None,
        "time_to_reach_s": float(tt[i_reach] - t0) if i_reach is not None else None,
        "overshoot_pct": max(0.0, float(np.max(beyond)) / abs(step) * 100.0) if step != 0 else 0.0,
        "peak_alt_m": float(np.max(zz)),
        "settling_time_s": settle_t - t0 if settle_t is not None else None,
    }
    if settle_t is not None:
        hold = tt >= settle_t
        err = zz[hold] - target_m
        m.update(hold_s=float(tt[-1] - settle_t), hold_rms_m=_rms(err), hold_max_err_m=float(np.max(np.abs(err))))
    else:
        m.update(hold_s=0.0, hold_rms_m=None, hold_max_err_m=None)
    m["peak_climb_mps"] = float(np.max(src["climb"][sel]))
    return m


def _touchdown(log: FlightLog, src: dict, use_truth: bool, t_end: float) -> tuple[float, float] | None:
    """(time, speed m/s) of the touchdown: after the step, the first sample on the ground; the speed is the last
    one in the air (the estimate's: the fastest sink of its last half second)."""
    t, z, climb = src["t"], src["alt"], src["climb"]
    after = t > t_end
    if use_truth:
        i_td = _first(after & (z <= GROUND_EPS_M))
        if i_td is not None and i_td > 0:
            return float(t[i_td]), float(-climb[i_td - 1])
    elif log.has("est"):
        i_td = _first(after & (z <= 0.05))
        if i_td is not None:
            recent = (t > t[i_td] - 0.5) & (t <= t[i_td])
            return float(t[i_td]), float(np.max(-climb[recent]))
    return None


def _estimator_figures(log: FlightLog, truth: dict | None, t0: float, td: tuple[float, float] | None) -> dict:
    """The estimate against ``truth`` over the flight (None: no truth in the log), and the gate's count."""
    m: dict = {"est_alt_rms_m": None, "est_climb_rms_mps": None, "est_alt_max_err_m": None}
    if truth is not None and log.has("est"):
        e, t = log["est"], truth["t"]
        t_last = td[0] if td else float(t[-1])
        # Touchdown left out: there the truth stops in one tick and the estimate some ticks later (a 0.5 m/s
        # error whose weight would depend on the sample rate); the sweep's figures leave it out the same way.
        w = (e["t"] >= t0) & (e["t"] < t_last)
        te = e["t"][w]
        d_alt = e["alt"][w] - np.interp(te, t, truth["alt"])
        d_climb = e["climb"][w] - np.interp(te, t, truth["climb"])
        m.update(
            est_alt_rms_m=_rms(d_alt),
            est_climb_rms_mps=_rms(d_climb),
            est_alt_max_err_m=float(np.max(np.abs(d_alt))) if len(d_alt) else None,
        )
    if log.has("estst"):
        st = log["estst"]
        m["est_gate_exceeded"] = int(np.sum(st["ratio"][st["t"] >= t0] > 1.0))
    return m


def _thrust_figures(log: FlightLog) -> dict:
    """Thrust T = k_u·u² against its limit T_max = THR_MAX_G·m·g (paper eq. 12, 14); empty without u."""
    if not log.has("u"):
        return {}
    ku, mass, gmax = log.param("VEH_KU"), log.param("VEH_MASS"), log.param("THR_MAX_G")
    thrust = ku * np.square(log["u"]["u"])
    limit = gmax * mass * G_MPS2
    return {
        "max_thrust_n": float(np.max(thrust)),
        "thrust_limit_n": limit,
        "thrust_saturated": bool(np.max(thrust) >= 0.999 * limit),
    }


def _landed_disarmed(log: FlightLog, t_end: float) -> bool:
    """Landed and disarmed at the end of the log (after the step)?"""
    landed = (
        log.has("landed")
        and int(log["landed"]["state"][-1]) == mavlink.MAV_LANDED_STATE_ON_GROUND
        and float(log["landed"]["t"][-1]) > t_end
    )
    disarmed = log.has("hb") and float(log["hb"]["armed"][-1]) == 0.0 and float(log["hb"]["t"][-1]) > t_end
    return bool(landed and disarmed)


# -- criteria and the table -------------------------------------------------------------------------------
def check(m: dict, c: Criteria) -> list[dict]:
    def row(name, value, limit, ok, unit=""):
        return {"name": name, "value": value, "limit": limit, "unit": unit, "ok": bool(ok)}

    def le(key, limit):
        v = m.get(key)
        return v is not None and math.isfinite(v) and v <= limit

    rows = [
        row(
            "time_to_reach_s",
            m.get("time_to_reach_s"),
            c.max_time_to_reach_s,
            le("time_to_reach_s", c.max_time_to_reach_s),
            "s",
        ),
        row(
            "overshoot_pct", m.get("overshoot_pct"), c.max_overshoot_pct, le("overshoot_pct", c.max_overshoot_pct), "%"
        ),
        row("hold_rms_m", m.get("hold_rms_m"), c.max_hold_rms_m, le("hold_rms_m", c.max_hold_rms_m), "m"),
        row(
            "est_alt_rms_m", m.get("est_alt_rms_m"), c.max_est_alt_rms_m, le("est_alt_rms_m", c.max_est_alt_rms_m), "m"
        ),
        row(
            "touchdown_speed_mps",
            m.get("touchdown_speed_mps"),
            c.max_touchdown_mps,
            le("touchdown_speed_mps", c.max_touchdown_mps),
            "m/s",
        ),
    ]
    if c.min_hold_s > 0:
        rows.append(row("hold_s", m.get("hold_s"), c.min_hold_s, (m.get("hold_s") or 0.0) >= c.min_hold_s, "s"))
    if c.require_landed:
        rows.append(row("landed_disarmed", m.get("landed_disarmed"), True, m.get("landed_disarmed") is True))
    return rows


def _v(value, spec: str, unit: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:{spec}} {unit}".rstrip()


def summary_table(m: dict, checks: list[dict] | None = None) -> str:
    """The flight's numbers as a table for people; with ``checks``, the limit and the verdict of each."""
    limits = {c["name"]: c for c in (checks or [])}
    tgt = m["target_alt_m"]
    rows = [
        ("time_to_reach_s", f"time to reach {tgt:g} m (±{m['band_m']:.2g} m)", ".2f", "s"),
        ("rise_time_s", "rise time 10–90 %", ".2f", "s"),
        ("overshoot_pct", "overshoot", ".2f", "%"),
        ("settling_time_s", f"settling time (±{m['band_m']:.2g} m)", ".2f", "s"),
        ("hold_s", "hold (settled until the next command)", ".1f", "s"),
        ("hold_rms_m", f"hold RMS of altitude − {tgt:g} m", ".3f", "m"),
        ("hold_max_err_m", "hold max |error|", ".3f", "m"),
        ("est_alt_rms_m", "estimator RMS altitude (vs truth)", ".3f", "m"),
        ("est_climb_rms_mps", "estimator RMS climb rate (vs truth)", ".3f", "m/s"),
        ("peak_climb_mps", "peak climb rate", ".2f", "m/s"),
        ("max_thrust_n", f"max thrust (limit {_v(m.get('thrust_limit_n'), '.1f', 'N')})", ".1f", "N"),
        ("touchdown_speed_mps", "touchdown speed", ".2f", "m/s"),
        ("landed_disarmed", "landed and disarmed", "", ""),
    ]
    w = max(len(label) for _k, label, _s, _u in rows)
    lines = [f"{'metric':<{w}}  {'value':>10}  {'limit':>9}  result", "-" * (w + 31)]
    for key, label, spec, unit in rows:
        c = limits.get(key)
        lim, verdict = "", ""
        if c is not None:
            op = "≥" if key == "hold_s" else "" if isinstance(c["limit"], bool) else "≤"
            lim = f"{op} {c['limit']:g} {c['unit']}".strip() if not isinstance(c["limit"], bool) else "yes"
            verdict = "ok" if c["ok"] else "FAIL"
        lines.append(f"{label:<{w}}  {_v(m.get(key), spec, unit):>10}  {lim:>9}  {verdict}".rstrip())
    return "\n".join(lines)


def run(ctx: Context) -> Result:
    a = ctx.args
    log = read_tlog_or_fail(a.log)
    report = mission_report(log)
    try:
        m = analyze(log, a.target, a.band)
    except GcsError:
        if report is None or a.check:
            raise
        return Result({"mission": report}, f"{a.log}: no takeoff step to measure\n\n" + report_table(report))
    checks = check(m, Criteria(min_hold_s=a.min_hold)) if a.check else None
    data = {"metrics": m}
    head = f"{a.log} ({m['source']}, takeoff at {m['takeoff_at_s']:.2f} s found by {m['takeoff_found_by']})"
    text = head + "\n" + summary_table(m, checks)
    if report is not None:
        data["mission"] = report
        text += "\n\n" + report_table(report)
    if checks is None:
        return Result(data, text)
    data["checks"] = checks
    failed = [c["name"] for c in checks if not c["ok"]]
    data["passed"] = not failed
    if failed:
        return Result(data, text, ok=False, error="criteria not met: " + ", ".join(failed))
    return Result(data, text)


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
