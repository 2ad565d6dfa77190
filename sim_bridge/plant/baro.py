"""Barometer model: ISA static pressure from altitude, with seeded noise, bias drift and quantisation.

Weather and temperature move a real barometer's pressure altitude by metres over a flight. That drift is a
steady rate (``drift_mps``) plus a random walk whose standard deviation reaches ``walk_m`` after
``WALK_REF_S`` seconds; it draws from a generator of its own (``drift_rng``), so a run without drift has the same
noise draws, hence the same flight, as before.

ISA troposphere (ICAO Doc 7488): p = p0·(1 − L·h / T0)^(g·M / (R·L)), with p0 = 1013.25 hPa at sea level,
T0 = 288.15 K, L = 0.0065 K/m, g·M/(R·L) = 5.25588. Temperature T = T0 − L·h.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .streams import normals

P0_HPA = 1013.25
T0_K = 288.15
LAPSE_KPM = 0.0065
ISA_EXP = 5.25588
WALK_REF_S = 100.0  # the random walk's sigma is walk_m after this long


def isa_pressure_hpa(amsl_m: float) -> float:
    """Static pressure (hPa) at geopotential altitude ``amsl_m`` (m above mean sea level)."""
    return P0_HPA * (1.0 - LAPSE_KPM * amsl_m / T0_K) ** ISA_EXP


def isa_temperature_c(amsl_m: float) -> float:
    return T0_K - LAPSE_KPM * amsl_m - 273.15


@dataclass(frozen=True)
class BaroConfig:
    """``noise_std_m``: Gaussian noise as altitude-equivalent metres (converted at the local gradient);
    ``bias_drift_mps``: random-walk intensity of the bias (m/√s); ``quant_hpa``: output resolution (0 = none);
    ``field_amsl_m``: height of the ground above sea level; ``drift_mps``: steady drift of the pressure altitude
    (m/s, either sign); ``walk_m``: sigma of the drift's random walk after ``WALK_REF_S`` (m)."""

    noise_std_m: float = 0.1
    bias_drift_mps: float = 0.0
    quant_hpa: float = 0.0
    field_amsl_m: float = 0.0
    drift_mps: float = 0.0
    walk_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("noise_std_m", "bias_drift_mps", "quant_hpa", "walk_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"BaroConfig.{name} must be finite and >= 0, got {v!r}")
        if not math.isfinite(self.drift_mps):
            raise ValueError(f"BaroConfig.drift_mps must be finite, got {self.drift_mps!r}")


class BaroReading(NamedTuple):
    press_hpa: float
    temp_c: float
    alt_amsl_m: float  # the altitude the reading corresponds to, noise included (for logs)


class Barometer:
    """Reads the true altitude above ground; randomness only from the injected ``rng`` (and ``drift_rng`` for
    the drift's random walk)."""

    def __init__(
        self, rng: np.random.Generator, config: BaroConfig | None = None, drift_rng: np.random.Generator | None = None
    ) -> None:
        self.rng = rng
        self._normal = normals(rng)  # the noise and the bias's walk, in the order they are asked for
        self.config = config or BaroConfig()
        if self.config.walk_m > 0.0 and drift_rng is None:
            raise ValueError("Barometer: a drift random walk needs its own generator (drift_rng)")
        self.drift_rng = drift_rng
        self._drifts = self.config.drift_mps != 0.0 or self.config.walk_m > 0.0
        self.drift_m = 0.0  # weather/temperature drift of the pressure altitude so far (m)
        self.bias_m = 0.0
        self.glitch_m = 0.0  # fault injection: an added altitude offset (e.g. +20 m for a glitch test)
        self.failed = False  # fault injection: the sensor gives no reading (NaN pressure)
        # Fault injection in the in-process sim (sim_bridge.batch.sim_loop): every reading through it.
        self.through: Callable[[BaroReading], BaroReading] | None = None

    def read(self, alt_m: float, dt_s: float) -> BaroReading:
        reading = self._read(alt_m, dt_s)
        through = self.through
        return reading if through is None else through(reading)

    def _read(self, alt_m: float, dt_s: float) -> BaroReading:
        c = self.config
        if c.bias_drift_mps > 0.0:
            self.bias_m += c.bias_drift_mps * math.sqrt(dt_s) * self._normal()
        if self._drifts:
            self._drift(dt_s)
        noise = c.noise_std_m * self._normal() if c.noise_std_m > 0.0 else 0.0
        h = c.field_amsl_m + alt_m + self.bias_m + self.drift_m + noise + self.glitch_m
        if self.failed:
            return BaroReading(math.nan, isa_temperature_c(c.field_amsl_m + alt_m), math.nan)
        p = isa_pressure_hpa(h)
        if c.quant_hpa > 0.0:
            p = round(p / c.quant_hpa) * c.quant_hpa
        return BaroReading(p, isa_temperature_c(c.field_amsl_m + alt_m), h)

    def _drift(self, dt_s: float) -> None:
        c = self.config
        self.drift_m += c.drift_mps * dt_s
        if c.walk_m > 0.0 and self.drift_rng is not None:
            self.drift_m += c.walk_m * math.sqrt(dt_s / WALK_REF_S) * float(self.drift_rng.standard_normal())
