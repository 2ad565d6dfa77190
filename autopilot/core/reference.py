"""Altitude reference generator: a climb-rate and acceleration limited path to the target altitude.

Its output (alt, climb, accel) feeds the controller's position error and its velocity and acceleration
feed-forward. The velocity demand follows a square-root law near the target (like ArduPilot's
``sqrt_controller``) so the path stops at the target with the acceleration limit and does not overshoot.
Switched off, the controller sees the raw step (alt = target, climb = accel = 0), as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .controller import Setpoint
from .errors import ConfigError
from .hotpath import clamp, new_record


@dataclass(frozen=True)
class ReferenceLimits:
    """``climb_max_mps`` up, ``sink_max_mps`` down (both > 0), ``accel_max_mps2`` (> 0)."""

    climb_max_mps: float = 2.5
    sink_max_mps: float = 1.5
    accel_max_mps2: float = 2.5

    def __post_init__(self) -> None:
        for name in ("climb_max_mps", "sink_max_mps", "accel_max_mps2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"ReferenceLimits.{name} must be a positive finite number, got {v!r}")


def _shape(lim: ReferenceLimits) -> tuple[float, float]:
    """(gain 1/s, linear region m) of the velocity law: velocity that still allows stopping at the target with a_max
    (sqrt law), linear near zero so the demand is smooth, capped by the climb and sink limits."""
    gain = lim.accel_max_mps2 / max(lim.climb_max_mps, lim.sink_max_mps) * 2.0
    return gain, lim.accel_max_mps2 / (gain * gain)


def stopping_point(alt_m: float, climb_mps: float, limits: ReferenceLimits) -> float:
    """Where a path moving at ``climb_mps`` stops under ``limits``: the inverse of the velocity law in
    :meth:`ReferenceGenerator.update`, so a target set here is approached without a jump in the demand (the
    same idea as ArduPilot's ``AC_PosControl`` stopping point)."""
    gain, lin_region = _shape(limits)
    speed = abs(climb_mps)
    if speed <= gain * lin_region:
        dist = speed / gain
    else:
        dist = speed * speed / (2.0 * limits.accel_max_mps2) + 0.5 * lin_region
    return alt_m + math.copysign(dist, climb_mps)


class ReferenceGenerator:
    """Integrates a kinematic reference toward ``target_alt_m`` within the limits."""

    def __init__(self, limits: ReferenceLimits | None = None, enabled: bool = True) -> None:
        self.limits = limits or ReferenceLimits()
        self._shape_for: ReferenceLimits | None = None  # the limits _shape (gain, linear region) was computed for
        self._shape = (0.0, 0.0)
        self.enabled = enabled
        self.target_alt_m = 0.0
        self.alt_m = 0.0
        self.climb_mps = 0.0
        self.accel_mps2 = 0.0

    def reset(self, alt_m: float, climb_mps: float = 0.0) -> None:
        """Start the path at the vehicle's state (no jump in the reference)."""
        self.alt_m = float(alt_m)
        self.climb_mps = float(climb_mps)
        self.accel_mps2 = 0.0
        self.target_alt_m = float(alt_m)

    def set_target(self, alt_m: float) -> None:
        if math.isfinite(alt_m):
            self.target_alt_m = float(alt_m)

    @property
    def done(self) -> bool:
        return abs(self.target_alt_m - self.alt_m) < 1e-6 and abs(self.climb_mps) < 1e-6

    def update(self, dt_s: float) -> Setpoint:
        """Advance the path by ``dt_s`` and return the setpoint for this tick."""
        if not self.enabled:
            self.alt_m, self.climb_mps, self.accel_mps2 = self.target_alt_m, 0.0, 0.0
            return new_record(Setpoint, (self.target_alt_m, 0.0, 0.0))
        lim = self.limits
        if lim is not self._shape_for:  # constants of the limits (see _shape)
            self._shape = _shape(lim)
            self._shape_for = lim
        gain, lin_region = self._shape
        a_max = lim.accel_max_mps2
        target, climb = self.target_alt_m, self.climb_mps
        err = target - self.alt_m
        dist = abs(err)
        if dist <= lin_region:
            v_des = gain * err
        else:
            v_des = math.copysign(math.sqrt(2.0 * a_max * (dist - 0.5 * lin_region)), err)
        v_des = clamp(v_des, -lim.sink_max_mps, lim.climb_max_mps)
        accel = clamp((v_des - climb) / dt_s, -a_max, a_max)
        if dist < 1e-4 and abs(climb) < a_max * dt_s:
            self.alt_m, self.climb_mps, self.accel_mps2 = target, 0.0, 0.0
            return new_record(Setpoint, (target, 0.0, 0.0))
        alt = self.alt_m = self.alt_m + (climb * dt_s + 0.5 * accel * dt_s * dt_s)
        climb = self.climb_mps = climb + accel * dt_s
        self.accel_mps2 = accel
        return new_record(Setpoint, (alt, climb, accel))

    def update_rate(self, climb_mps: float, accel_max_mps2: float, dt_s: float) -> Setpoint:
        """Advance the path by ``dt_s`` at the climb rate ``climb_mps``, reached within ``accel_max_mps2`` (ArduCopter's
        ``set_pos_target_z_from_climb_rate_cm``: the rate shaped, the position integrated); the target follows
        the path, so a later :meth:`update` holds where it is."""
        climb = self.climb_mps
        accel = clamp((climb_mps - climb) / dt_s, -accel_max_mps2, accel_max_mps2)
        alt = self.alt_m = self.alt_m + (climb * dt_s + 0.5 * accel * dt_s * dt_s)
        climb = self.climb_mps = climb + accel * dt_s
        self.accel_mps2 = accel
        self.target_alt_m = alt
        return new_record(Setpoint, (alt, climb, accel))
