"""Vertical wind: Dryden-style turbulence (seeded) acting on the vehicle through its drag, plus the gust pulse.

The vertical Dryden spectrum (MIL-F-8785C) is shaped by G(s) = (1 + √3·T·s) / (1 + T·s)², T = L / V, with L the
turbulence length scale and V the mean wind that carries the frozen turbulence past a hovering vehicle (Taylor's
hypothesis). It is realised as two first-order lags in cascade, x1' = (η − x1)/T, x2' = (x1 − x2)/T, and the
output w = √3·x1 + (1 − √3)·x2, advanced once per tick with the exact discrete transition; the output is scaled so
that its stationary standard deviation is ``sigma_mps`` (solved from the discrete Lyapunov equation).

The air moving at w (m/s, up) acts through the linear drag of the plant: F = B·w (paper eq. 7's −B·ż becomes
−B·(ż − w)). Randomness comes only from the injected generator (the sim gives the wind one of its own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .dynamics import DisturbanceFn

SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True)
class WindConfig:
    """``sigma_mps``: turbulence intensity (m/s, 0 = none); ``length_m``: its length scale L (m); ``mean_mps``: the
    mean horizontal wind V carrying it past the vehicle (m/s)."""

    sigma_mps: float = 0.0
    length_m: float = 20.0
    mean_mps: float = 5.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma_mps) and self.sigma_mps >= 0.0):
            raise ValueError(f"WindConfig.sigma_mps must be finite and >= 0, got {self.sigma_mps!r}")
        for name in ("length_m", "mean_mps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"WindConfig.{name} must be finite and > 0, got {v!r}")

    @property
    def tau_s(self) -> float:
        return self.length_m / self.mean_mps


class DrydenWind:
    """``step()`` once a tick (of the ``dt_s`` it was built for) advances the turbulence; ``w_mps`` is the vertical
    air speed held over the tick."""

    def __init__(self, rng: np.random.Generator, config: WindConfig, dt_s: float) -> None:
        self.rng = rng
        self.config = config
        tau = config.tau_s
        a = math.exp(-dt_s / tau)
        # Exact transition of the two cascaded lags over dt: [[a, 0], [(dt/τ)·a, a]].
        self._a, self._c = a, dt_s / tau * a
        phi = np.array([[a, 0.0], [self._c, a]])
        # White noise through the first lag, one draw a tick (its discrete variance, without scaling: see below).
        q = np.array([[1.0 - a * a, 0.0], [0.0, 0.0]])
        p = np.linalg.solve(np.eye(4) - np.kron(phi, phi), q.reshape(4)).reshape(2, 2)  # P = Φ·P·Φᵀ + Q
        h = np.array([SQRT3, 1.0 - SQRT3])
        var = float(h @ p @ h)
        self._gain = config.sigma_mps / math.sqrt(var) if var > 0.0 else 0.0
        self._b = math.sqrt(1.0 - a * a)
        self.x1 = self.x2 = 0.0
        self.w_mps = 0.0

    def step(self) -> float:
        x1 = self.x1
        self.x1 = self._a * x1 + self._b * float(self.rng.standard_normal())
        self.x2 = self._c * x1 + self._a * self.x2
        self.w_mps = self._gain * (SQRT3 * self.x1 + (1.0 - SQRT3) * self.x2)
        return self.w_mps


def disturbance_with_wind(gust: DisturbanceFn | None, wind: DrydenWind, drag_nspm: float) -> DisturbanceFn:
    """The plant's ``disturbance(t_s) -> force_n``: the gust pulse (if any) plus the drag of the wind held over
    the tick, B·w."""
    if gust is None:
        return lambda _t: drag_nspm * wind.w_mps
    return lambda t: gust(t) + drag_nspm * wind.w_mps
