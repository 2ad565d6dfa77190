"""PID altitude controller with gravity feed-forward (paper eq. 8–15).

    e_z = z_ref − z                       (8)
    e_v = ż_ref − ż   (= −ż for a raw step) (9)
    a_cmd = a_ff + Kp·e_z + Ki·ξ + Kd·e_v  (10, a_ff = z̈_ref + (B/m)·ż_ref), ξ = ∫e_z dt clamped to [ξ_min, ξ_max] (15)
    T_cmd = m·(g + a_cmd) clamped to [0, T_max]  (11, 14)
    u_cmd = sqrt(T_cmd / k_u)               (13)

With a hover throttle learnt in flight (:mod:`.hover`) the same demand maps through the learnt hover command u_h,
u_cmd = u_h·sqrt((g + a_cmd)/g), within the same command range; with the model's it is eq. 13 exactly.

Semantics follow PX4's ``PID`` and ArduPilot's ``AC_PID``: explicit dt; the derivative acts on the measured
climb rate, not on the differentiated error (no kick on a step); the integrator limit is separate from the
output limit; while the thrust saturates the integrator may only shrink; non-finite input is refused and the
previous command is held; every term is exposed for logging.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .errors import ConfigError
from .hotpath import clamp, new_record
from .model import VehicleModel


@dataclass(frozen=True)
class PidGains:
    """Gains of eq. 10 (kp 1/s², ki 1/s³, kd 1/s) and the integral clamp ξ (m·s) of eq. 15."""

    kp: float
    ki: float
    kd: float
    i_min_ms: float
    i_max_ms: float

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "i_min_ms", "i_max_ms"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"PidGains.{name} must be finite, got {getattr(self, name)!r}")
        if min(self.kp, self.ki, self.kd) < 0.0:
            raise ConfigError(f"PID gains must be >= 0, got kp={self.kp} ki={self.ki} kd={self.kd}")
        if self.i_min_ms > self.i_max_ms:
            raise ConfigError(f"integral clamp: i_min_ms {self.i_min_ms} > i_max_ms {self.i_max_ms}")


class Setpoint(NamedTuple):
    """Altitude reference with optional velocity and acceleration feed-forward (positive up)."""

    alt_m: float
    climb_mps: float = 0.0
    accel_mps2: float = 0.0


class ControlTerms(NamedTuple):
    """Everything the controller computed on one tick, for logs and PID_TUNING."""

    err_alt_m: float
    err_climb_mps: float
    p_mps2: float
    i_mps2: float
    d_mps2: float
    ff_mps2: float
    integral_ms: float
    accel_cmd_mps2: float
    thrust_n: float
    u: float
    saturation: int  # -1 thrust at 0, +1 thrust at T_max, 0 inside
    valid: bool = True


class AltitudeController:
    """The control law as a plain class: no clocks, no parameters read, no I/O."""

    def __init__(self, model: VehicleModel, gains: PidGains) -> None:
        self.model = model
        self.gains = gains
        self.integral_ms = 0.0
        self.last_terms: ControlTerms | None = None
        self.refused_count = 0
        # The hover throttle in use relative to the model's (see .hover): 1.0 maps as the model does.
        self._ratio2, self._u_scale = 1.0, 1.0

    def set_hover_ratio(self, ratio: float) -> None:
        """Map through a hover command ``1/ratio`` times the model's (``ratio`` = h_model / h, see .hover): the
        thrust is clamped to T_max·ratio² and the model's command divided by ``ratio``, so u = u_h·sqrt((g + a)/g)
        within the same command range."""
        self._ratio2, self._u_scale = ratio * ratio, 1.0 / ratio

    def set_gains(self, gains: PidGains) -> None:
        """Apply new gains (live tuning); the integral is re-clamped to the new limits."""
        self.gains = gains
        self.integral_ms = min(max(self.integral_ms, gains.i_min_ms), gains.i_max_ms)

    def reset(self) -> None:
        self.integral_ms = 0.0
        self.last_terms = None

    def _thrust(self, accel_cmd: float) -> tuple[float, int]:
        model = self.model
        t = model.mass_kg * (model.gravity_mps2 + accel_cmd)
        if t <= 0.0:
            return 0.0, -1
        thrust_max = model.thrust_max_n * self._ratio2
        if t >= thrust_max:
            return thrust_max, 1
        return t, 0

    def update(
        self, alt_m: float, climb_mps: float, setpoint: Setpoint, dt_s: float, cancel_mps2: float = 0.0
    ) -> tuple[float, ControlTerms]:
        """One tick. Returns (u_cmd, terms). Refused input returns the previous command, ``terms.valid`` false.
        ``cancel_mps2``: an acceleration to cancel through the feed-forward (the disturbance observer's estimate)."""
        isfinite = math.isfinite
        sp_alt_m, sp_climb_mps, sp_accel_mps2 = setpoint
        if (
            not (
                isfinite(alt_m)
                and isfinite(climb_mps)
                and isfinite(sp_alt_m)
                and isfinite(sp_climb_mps)
                and isfinite(sp_accel_mps2)
                and isfinite(dt_s)
            )
            or dt_s <= 0.0
        ):
            self.refused_count += 1
            prev = self.last_terms
            u = prev.u if prev is not None else self.model.u_hover * self._u_scale
            thrust = self.model.thrust_n(u / self._u_scale)
            return u, ControlTerms(math.nan, math.nan, 0.0, 0.0, 0.0, 0.0, self.integral_ms, 0.0, thrust, u, 0, False)
        g, model = self.gains, self.model
        ki = g.ki
        e_z = sp_alt_m - alt_m
        e_v = sp_climb_mps - climb_mps
        p = g.kp * e_z
        d = g.kd * e_v
        # Feed-forward of the reference's acceleration plus the drag its climb rate will meet (B/m·ż_ref),
        # so a shaped climb is tracked without a steady lag; zero for the paper's raw step. Less what is cancelled.
        ff = sp_accel_mps2 - cancel_mps2 + model.drag_nspm / model.mass_kg * sp_climb_mps
        xi_old = self.integral_ms
        xi = clamp(xi_old + e_z * dt_s, g.i_min_ms, g.i_max_ms)
        a_cmd = ff + p + ki * xi + d
        thrust, sat = self._thrust(a_cmd)
        if sat != 0 and abs(xi) > abs(xi_old):
            # Anti-windup: while saturated the integrator may only shrink.
            xi = xi_old
            a_cmd = ff + p + ki * xi + d
            thrust, sat = self._thrust(a_cmd)
        self.integral_ms = xi
        u = model.u_for_thrust(thrust) * self._u_scale
        terms = new_record(ControlTerms, (e_z, e_v, p, ki * xi, d, ff, xi, a_cmd, thrust, u, sat, True))
        self.last_terms = terms
        return u, terms
