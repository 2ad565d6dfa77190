"""A flight's figures from its per-tick record, with the names and definitions of ``vtol-gcs analyze``.

The step runs from the takeoff command to the end of the hold (the land command, in the demo's flight):
- rise time 10 % → 90 % of the step; time to reach: takeoff → first inside the band (± band % of the step);
- overshoot: the highest point beyond the target, % of the step;
- settling time: takeoff → inside the band for the rest of the step; the hold runs from then to the step's end
  (or, with ``hold_from_reach``, from first reaching the band), hold RMS / max of (altitude − target) over it;
- estimator RMS: estimate − truth, altitude and climb rate, from takeoff to the tick before touchdown;
- touchdown speed: the true sink rate at the last tick in the air; max thrust k_u·u² against THR_MAX_G·m·g
  (paper eq. 12, 14) and the time spent within 0.1 % of that limit.
Figures a flight cannot give (no landing, never settled) are None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.core.model import TABLE_1

GROUND_EPS_M = 1e-3  # the plant holds z = 0 on the ground exactly (analyze's rule)

# name -> (unit, lowest possible value, highest possible value): what a criterion may ask of it
METRICS: dict[str, tuple[str, float, float]] = {
    "time_to_reach_s": ("s", 0.0, math.inf),
    "rise_time_s": ("s", 0.0, math.inf),
    "overshoot_pct": ("%", 0.0, math.inf),
    "settling_time_s": ("s", 0.0, math.inf),
    "hold_s": ("s", 0.0, math.inf),
    "hold_rms_m": ("m", 0.0, math.inf),
    "hold_max_err_m": ("m", 0.0, math.inf),
    "peak_alt_m": ("m", 0.0, math.inf),
    "peak_climb_mps": ("m/s", -math.inf, math.inf),
    "est_alt_rms_m": ("m", 0.0, math.inf),
    "est_climb_rms_mps": ("m/s", 0.0, math.inf),
    "est_alt_max_err_m": ("m", 0.0, math.inf),
    "max_thrust_n": ("N", 0.0, math.inf),
    "thrust_saturated_s": ("s", 0.0, math.inf),
    "touchdown_speed_mps": ("m/s", -math.inf, math.inf),
    "flight_time_s": ("s", 0.0, math.inf),
    "landed_disarmed": ("", 0.0, 1.0),
    # mission scenario only: the plan flown (its takeoff item is the step above)
    "mission_time_s": ("s", 0.0, math.inf),  # MISSION_START to the mission's end (landed and disarmed, or COMPLETE)
    "items_reached": ("", 0.0, math.inf),  # distinct items reached
    "reached_err_max_m": ("m", 0.0, math.inf),  # worst |truth - item altitude| at an altitude item's reached tick
    "hold_err_max_s": ("s", 0.0, math.inf),  # worst |hold flown - hold asked| (reached to the next item's start)
}
LANDING_ONLY = ("touchdown_speed_mps", "flight_time_s", "landed_disarmed")
MISSION_ONLY = ("mission_time_s", "items_reached", "reached_err_max_m", "hold_err_max_s")


@dataclass
class FlightRecord:
    """What a lean flight keeps: tick indices of its events and five per-tick series (``n`` ticks)."""

    dt_s: float
    target_m: float
    band_pct: float = 2.0
    hold_from_reach: bool = False
    takeoff_k: int = 0
    step_end_k: int = 0
    n: int = 0
    landed_disarmed: bool | None = None
    ku_model: float = TABLE_1.thrust_coeff_n
    thrust_limit_n: float = math.inf
    alt: np.ndarray = field(default_factory=lambda: np.zeros(0))
    climb: np.ndarray = field(default_factory=lambda: np.zeros(0))
    est_alt: np.ndarray = field(default_factory=lambda: np.zeros(0))
    est_climb: np.ndarray = field(default_factory=lambda: np.zeros(0))
    u: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if len(idx) else None


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else None


def flight_metrics(r: FlightRecord, landing: bool) -> dict:
    """The figures of one flight (see the module docstring); every key of :data:`METRICS`."""
    dt, target = r.dt_s, r.target_m
    k0, k1 = r.takeoff_k, r.step_end_k
    zz = r.alt[k0:k1]
    t_rel = np.arange(len(zz)) * dt
    z0 = float(r.alt[k0])
    step = target - z0
    sign = 1.0 if step >= 0 else -1.0
    frac = (zz - z0) / step if step != 0 else np.ones_like(zz)
    i10, i90 = _first(frac >= 0.1), _first(frac >= 0.9)
    band_m = r.band_pct / 100.0 * abs(step)
    inside = np.abs(zz - target) <= band_m
    i_reach = _first(inside)
    m: dict = {k: None for k in METRICS}
    m["rise_time_s"] = float(t_rel[i90] - t_rel[i10]) if i10 is not None and i90 is not None else None
    m["time_to_reach_s"] = float(t_rel[i_reach]) if i_reach is not None else None
    m["overshoot_pct"] = max(0.0, float(np.max((zz - target) * sign)) / abs(step) * 100.0) if step else 0.0
    m["peak_alt_m"] = float(np.max(zz))
    m["peak_climb_mps"] = float(np.max(r.climb[k0:k1]))
    i_settle = None
    if len(inside) and inside[-1]:
        outside = np.flatnonzero(~inside)
        i_settle = int(outside[-1] + 1) if len(outside) else 0
        m["settling_time_s"] = float(t_rel[i_settle])
    i_hold = i_reach if r.hold_from_reach else i_settle
    if i_hold is not None:
        err = zz[i_hold:] - target
        m["hold_s"] = float(t_rel[-1] - t_rel[i_hold])
        m["hold_rms_m"] = _rms(err)
        m["hold_max_err_m"] = float(np.max(np.abs(err)))
    else:
        m["hold_s"] = 0.0
    k_end = r.n
    if landing:
        after = np.arange(r.n) >= k1
        i_td = _first(after & (r.alt <= GROUND_EPS_M))
        if i_td is not None and i_td > 0:
            m["touchdown_speed_mps"] = float(-r.climb[i_td - 1])
            m["flight_time_s"] = (i_td - k0) * dt
            # The estimator's figures stop before touchdown: there the truth stops in one tick and the estimate a
            # few ticks later, a half-metre-per-second error that one tick (or one 10 Hz sample in SITL) weighs
            # very differently.
            k_end = i_td
        m["landed_disarmed"] = bool(r.landed_disarmed)
    d_alt = r.est_alt[k0:k_end] - r.alt[k0:k_end]
    m["est_alt_rms_m"] = _rms(d_alt)
    m["est_climb_rms_mps"] = _rms(r.est_climb[k0:k_end] - r.climb[k0:k_end])
    m["est_alt_max_err_m"] = float(np.max(np.abs(d_alt))) if len(d_alt) else None
    thrust = r.ku_model * np.square(r.u[k0:])
    m["max_thrust_n"] = float(np.max(thrust)) if len(thrust) else 0.0
    m["thrust_saturated_s"] = float(np.count_nonzero(thrust >= 0.999 * r.thrust_limit_n) * dt)
    return m
