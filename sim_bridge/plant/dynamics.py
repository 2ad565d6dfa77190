"""Nonlinear vertical dynamics of the vehicle (paper eq. 7, 12, 14), integrated with fixed-step RK4.

    m·z̈ = k_u·u² − m·g − B·ż + F_ext(t)

Plain floats, no numpy: the lockstep sim steps it every tick. Ground contact: z ≥ 0; on the ground the
vehicle cannot sink and leaves only when the net upward force is positive (T + F_ext > m·g).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from autopilot.core.hotpath import clamp, new_record
from autopilot.core.model import TABLE_1

DisturbanceFn = Callable[[float], float]  # time_s -> external vertical force, newtons (positive up)


@dataclass(frozen=True)
class PlantParams:
    """Physical constants of the simulated vehicle; may differ from the autopilot's model at run time, but their
    defaults are one fact (paper Table 1): :class:`~autopilot.core.model.VehicleModel`'s."""

    mass_kg: float = TABLE_1.mass_kg
    gravity_mps2: float = TABLE_1.gravity_mps2
    thrust_coeff_n: float = TABLE_1.thrust_coeff_n
    drag_nspm: float = TABLE_1.drag_nspm
    thrust_max_g: float = TABLE_1.thrust_max_g

    def __post_init__(self) -> None:
        for name in ("mass_kg", "gravity_mps2", "thrust_coeff_n", "thrust_max_g"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"PlantParams.{name} must be a positive finite number, got {v!r}")
        if not (math.isfinite(self.drag_nspm) and self.drag_nspm >= 0.0):
            raise ValueError(f"PlantParams.drag_nspm must be finite and >= 0, got {self.drag_nspm!r}")

    @property
    def u_max(self) -> float:
        """sqrt(T_max / k_u): the largest motor command the plant accepts."""
        return math.sqrt(self.thrust_max_g * self.mass_kg * self.gravity_mps2 / self.thrust_coeff_n)

    @property
    def u_hover(self) -> float:
        return math.sqrt(self.mass_kg * self.gravity_mps2 / self.thrust_coeff_n)


class PlantState(NamedTuple):
    """True state: time (s), altitude (m, up), climb rate (m/s), acceleration (m/s²), thrust (N)."""

    time_s: float
    alt_m: float
    climb_mps: float
    accel_mps2: float
    thrust_n: float
    on_ground: bool


class VerticalPlant:
    """``step(u, dt_s)`` advances the true state by ``dt_s`` with the motor command held (zero-order hold)."""

    def __init__(
        self,
        params: PlantParams | None = None,
        alt_m: float = 0.0,
        climb_mps: float = 0.0,
        disturbance: DisturbanceFn | None = None,
        substeps: int = 4,
    ) -> None:
        self.p = params or PlantParams()
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.substeps = substeps
        self.disturbance = disturbance
        self._u_max_for: PlantParams | None = None  # the params _u_max was computed from (see clamp_u)
        self._u_max = 0.0
        self.reset(alt_m, climb_mps)

    def reset(self, alt_m: float = 0.0, climb_mps: float = 0.0, time_s: float = 0.0) -> None:
        if not (math.isfinite(alt_m) and alt_m >= 0.0):
            raise ValueError(f"initial altitude must be finite and >= 0, got {alt_m!r}")
        self.time_s = time_s
        self.alt_m = float(alt_m)
        self.climb_mps = float(climb_mps)
        self.u = 0.0
        self.accel_mps2 = 0.0
        # The mean acceleration over the last step (its change of climb rate over dt): what an IMU's delta-velocity
        # measures, a touchdown's stop included (accel_mps2, the end of the step's, is zero once on the ground).
        self.mean_accel_mps2 = 0.0

    def clamp_u(self, u: float) -> float:
        """Motor command limits [0, sqrt(T_max/k_u)]; a non-finite command is treated as motors off."""
        if not math.isfinite(u):
            return 0.0
        if self.p is not self._u_max_for:  # u_max is a square root: computed once per parameter set
            self._u_max, self._u_max_for = self.p.u_max, self.p
        return clamp(u, 0.0, self._u_max)

    def _force_n(self, t: float, thrust_n: float) -> float:
        f = thrust_n - self.p.mass_kg * self.p.gravity_mps2
        if self.disturbance is not None:
            f += self.disturbance(t)
        return f

    def _accel(self, t: float, v: float, thrust_n: float) -> float:
        return (self._force_n(t, thrust_n) - self.p.drag_nspm * v) / self.p.mass_kg

    def step(self, u: float, dt_s: float) -> PlantState:
        u = self.clamp_u(u)
        self.u = u
        thrust = self.p.thrust_coeff_n * u * u
        h = dt_s / self.substeps
        z, v, t = self.alt_m, self.climb_mps, self.time_s
        p, disturbance = self.p, self.disturbance
        drag, m = p.drag_nspm, p.mass_kg
        f_thrust = thrust - m * p.gravity_mps2
        f1 = f2 = f4 = f_thrust
        for _ in range(self.substeps):
            if disturbance is not None:  # _force_n at the stage times t, t + h/2, t + h
                f1 = f_thrust + disturbance(t)
                f2, f4 = f_thrust + disturbance(t + 0.5 * h), f_thrust + disturbance(t + h)
            if z <= 0.0 and v <= 0.0 and f1 <= 0.0:
                # Resting on the ground: the ground reaction cancels the net force.
                z, v = 0.0, 0.0
                t += h
                continue
            # RK4 on ż = v, v̇ = (F − B·v)/m: _accel's arithmetic written out (the same bits, no calls).
            k1z, k1v = v, (f1 - drag * v) / m
            k2z = v + 0.5 * h * k1v
            k2v = (f2 - drag * k2z) / m
            k3z = v + 0.5 * h * k2v
            k3v = (f2 - drag * k3z) / m
            k4z = v + h * k3v
            k4v = (f4 - drag * k4z) / m
            z += h / 6.0 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z)
            v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            t += h
            if z < 0.0:
                # Touchdown inside the sub-step: the ground stops the vehicle.
                z, v = 0.0, 0.0
        on_ground = z <= 0.0 and v <= 0.0
        if disturbance is None:  # _force_n and _accel written out: the net force is f_thrust
            self.accel_mps2 = 0.0 if on_ground and f_thrust <= 0.0 else (f_thrust - drag * v) / m
        else:
            self.accel_mps2 = 0.0 if on_ground and self._force_n(t, thrust) <= 0.0 else self._accel(t, v, thrust)
        self.mean_accel_mps2 = (v - self.climb_mps) / dt_s if dt_s > 0.0 else 0.0
        self.alt_m, self.climb_mps, self.time_s = z, v, t
        return new_record(PlantState, (t, z, v, self.accel_mps2, thrust, on_ground))  # what state(thrust) reads back

    def state(self, thrust_n: float | None = None) -> PlantState:
        thrust = self.p.thrust_coeff_n * self.u * self.u if thrust_n is None else thrust_n
        return PlantState(
            self.time_s,
            self.alt_m,
            self.climb_mps,
            self.accel_mps2,
            thrust,
            self.alt_m <= 0.0 and self.climb_mps <= 0.0,
        )
