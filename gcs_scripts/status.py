"""The vehicle's status as one line or one row: mode, altitude, climb, thrust and estimator health.

:class:`StatusTracker` listens to a :class:`~gcs_scripts.client.VehicleClient` for what its state does not
keep (ESTIMATOR_STATUS details, SYS_STATUS health bits and the rejected-sample count) and formats it.
Estimator health: ``OK`` (estimate valid, last baro sample inside the gate), ``GATE`` (last sample rejected:
test ratio above 1), ``BAD`` (no valid estimate or the barometer reported unhealthy), ``?`` (no report yet).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .client import VehicleClient, mavlink

CSV_FIELDS = (
    "time_s",
    "mode",
    "armed",
    "landed",
    "alt_m",
    "climb_mps",
    "thrust_pct",
    "est_health",
    "est_ratio",
    "est_innovation_m",
    "est_std_m",
    "est_rejected",
    "true_alt_m",
    "true_climb_mps",
)


@dataclass
class EstimatorReport:
    valid: bool | None = None
    ratio: float = math.nan  # innovation test ratio (NIS / gate): above 1 = sample rejected
    innovation_m: float = math.nan
    std_m: float = math.nan  # one-sigma altitude uncertainty of the estimate
    rejected: int = 0  # samples rejected by the gate so far (SYS_STATUS errors_count4)
    baro_ok: bool | None = None


class StatusTracker:
    def __init__(self, client: VehicleClient) -> None:
        self.client = client
        self.est = EstimatorReport()
        client.listeners.append(self.on_message)

    def detach(self) -> None:
        if self.on_message in self.client.listeners:
            self.client.listeners.remove(self.on_message)

    def on_message(self, msg) -> None:
        t = msg.get_type()
        if t == "ESTIMATOR_STATUS":
            self.est.valid = bool(msg.flags & mavlink.ESTIMATOR_POS_VERT_ABS)
            self.est.ratio = msg.pos_vert_ratio
            self.est.innovation_m = msg.vel_ratio  # our autopilot puts the baro innovation (m) here
            self.est.std_m = msg.pos_vert_accuracy
        elif t == "SYS_STATUS":
            self.est.baro_ok = bool(
                msg.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            )
            self.est.rejected = msg.errors_count4

    def health(self) -> str:
        e = self.est
        if e.valid is None:
            return "?"
        if not e.valid or e.baro_ok is False:
            return "BAD"
        if math.isfinite(e.ratio) and e.ratio > 1.0:
            return "GATE"
        return "OK"

    def row(self) -> dict:
        s = self.client.state
        return {
            "time_s": s.time_s,
            "mode": s.mode,
            "armed": s.armed,
            "landed": s.landed,
            "alt_m": s.alt_m,
            "climb_mps": s.climb_mps,
            "thrust_pct": s.thrust_pct,
            "est_health": self.health(),
            "est_ratio": self.est.ratio,
            "est_innovation_m": self.est.innovation_m,
            "est_std_m": self.est.std_m,
            "est_rejected": self.est.rejected,
            "true_alt_m": s.true_alt_m,
            "true_climb_mps": s.true_climb_mps,
        }

    def line(self, prefix: str = "") -> str:
        return format_line(self.row(), prefix)


def _num(x, spec: str) -> str:
    return format(x, spec) if isinstance(x, (int, float)) and math.isfinite(x) else "–"


def format_line(r: dict, prefix: str = "") -> str:
    line = (
        f"{prefix}t {_num(r['time_s'], '7.1f')} s | {r['mode']:<8} {'ARMED' if r['armed'] else 'disarmed':<8} "
        f"{r['landed']:<9} | alt {_num(r['alt_m'], '6.2f')} m  climb {_num(r['climb_mps'], '+5.2f')} m/s | "
        f"thrust {_num(r['thrust_pct'], '3.0f')} % | est {r['est_health']:<4} ratio {_num(r['est_ratio'], '4.2f')} "
        f"σ {_num(r['est_std_m'], '4.2f')} m rej {r['est_rejected']}"
    )
    if isinstance(r.get("true_alt_m"), float) and math.isfinite(r["true_alt_m"]):
        line += f" | truth {_num(r['true_alt_m'], '6.2f')} m"
    return line


def csv_value(x) -> str:
    if isinstance(x, bool):
        return "1" if x else "0"
    if isinstance(x, float):
        return "" if not math.isfinite(x) else f"{x:.4f}"
    return str(x)
