"""The vehicle's vertical model (paper eq. 7 and 12) and its physical constants (paper Table 1).

    m·z̈ = T − m·g − B·ż,   T = k_u·u²

Altitude ``z`` is positive up. ``u`` is the dimensionless motor command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

from .errors import ConfigError

GRAVITY_MPS2 = 9.81  # the one value of g (paper Table 1): the model, the plant and the tools import it


class NamedValues(Protocol):
    """What :meth:`VehicleModel.from_params` reads: values by parameter name (a ``ParamSet``, a dict)."""

    def __getitem__(self, name: str, /) -> float: ...


@dataclass(frozen=True)
class VehicleModel:
    """Physical constants of the vertical axis.

    Attributes are in SI units: ``mass_kg``, ``gravity_mps2``, ``thrust_coeff_n`` (k_u, newtons at u = 1),
    ``drag_nspm`` (B, N·s/m) and ``thrust_max_g`` (T_max as a multiple of m·g, paper eq. 14 uses 3).
    """

    mass_kg: float = 2.5
    gravity_mps2: float = GRAVITY_MPS2
    thrust_coeff_n: float = 30.0
    drag_nspm: float = 0.5
    thrust_max_g: float = 3.0

    def __post_init__(self) -> None:
        for name in ("mass_kg", "gravity_mps2", "thrust_coeff_n", "thrust_max_g"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"VehicleModel.{name} must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.drag_nspm) and self.drag_nspm >= 0.0):
            raise ConfigError(f"VehicleModel.drag_nspm must be finite and >= 0, got {self.drag_nspm!r}")
        if self.thrust_max_g <= 1.0:
            raise ConfigError(
                "VehicleModel.thrust_max_g must exceed 1 (the vehicle must be able to climb), "
                f"got {self.thrust_max_g!r}"
            )

    @classmethod
    def from_params(cls, p: NamedValues) -> VehicleModel:
        """The model the autopilot believes in, from its parameters (``VEH_MASS``, ``VEH_KU``, ``VEH_DRAG``,
        ``THR_MAX_G``; a :class:`~autopilot.core.params.ParamSet` or any mapping with those names)."""
        return cls(p["VEH_MASS"], GRAVITY_MPS2, p["VEH_KU"], p["VEH_DRAG"], p["THR_MAX_G"])

    @cached_property  # derived constants: asked for every tick, computed once (the model is frozen)
    def weight_n(self) -> float:
        """m·g, newtons."""
        return self.mass_kg * self.gravity_mps2

    @cached_property
    def thrust_max_n(self) -> float:
        """T_max = thrust_max_g·m·g (paper eq. 14), newtons."""
        return self.thrust_max_g * self.weight_n

    @cached_property
    def u_hover(self) -> float:
        """Equilibrium input u_eq = sqrt(m·g / k_u) (paper section 3; 0.9042 for Table 1)."""
        return math.sqrt(self.weight_n / self.thrust_coeff_n)

    @cached_property
    def u_max(self) -> float:
        """Largest motor command, sqrt(T_max / k_u)."""
        return math.sqrt(self.thrust_max_n / self.thrust_coeff_n)

    def thrust_n(self, u: float) -> float:
        """T = k_u·u² (paper eq. 12)."""
        return self.thrust_coeff_n * u * u

    def u_for_thrust(self, thrust_n: float) -> float:
        """u = sqrt(T / k_u) (paper eq. 13); ``thrust_n`` must already be clamped to [0, T_max]."""
        return math.sqrt(thrust_n / self.thrust_coeff_n)

    def accel_mps2(self, climb_mps: float, u: float) -> float:
        """z̈ from eq. 7 in free flight (no ground contact)."""
        return (self.thrust_n(u) - self.weight_n - self.drag_nspm * climb_mps) / self.mass_kg


TABLE_1 = VehicleModel()  # the paper's vehicle (Table 1), the defaults as values (a compiled class has none to read)
