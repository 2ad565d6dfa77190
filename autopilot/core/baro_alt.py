"""Barometric altitude: ISA inversion of static pressure and the ground-zero calibration.

h(p) = (T0 / L)·(1 − (p / p0)^(R·L / (g·M))), T0 = 288.15 K, L = 0.0065 K/m, R·L/(g·M) = 0.190263,
p0 = 1013.25 hPa (ICAO standard atmosphere). Altitude above home is h(p) − h(p_ground), with p_ground the
mean pressure over the first ``zero_s`` seconds of samples (PX4's and ArduPilot's ground calibration).
"""

from __future__ import annotations

import math

P0_HPA = 1013.25
T0_K = 288.15
LAPSE_KPM = 0.0065
INV_EXP = 1.0 / 5.25588  # R·L/(g·M) = 0.190263


def pressure_altitude_m(press_hpa: float) -> float:
    """ISA pressure altitude (m AMSL) of ``press_hpa``; NaN for a non-positive or non-finite pressure."""
    if not (math.isfinite(press_hpa) and press_hpa > 0.0):
        return math.nan
    return T0_K / LAPSE_KPM * (1.0 - (press_hpa / P0_HPA) ** INV_EXP)


class BaroZero:
    """Averages the ground pressure over ``zero_s`` of vehicle time, then reports altitude above it."""

    def __init__(self, zero_s: float = 1.0) -> None:
        self.zero_s = zero_s
        self.restart()

    def restart(self) -> None:
        self._sum_hpa = 0.0
        self._n = 0
        self._span_s = 0.0
        self.ground_hpa = math.nan
        self.ground_amsl_m = math.nan
        self.done = False  # the ground pressure is known (finite): kept as a plain attribute, read every tick

    def add(self, press_hpa: float, dt_s: float) -> float:
        """Feed one sample; returns altitude above ground (m), or NaN while still calibrating."""
        if not (math.isfinite(press_hpa) and press_hpa > 0.0):
            return math.nan
        if not self.done:
            self._sum_hpa += press_hpa
            self._n += 1
            self._span_s += dt_s
            if self._span_s >= self.zero_s and self._n >= 5:
                self.ground_hpa = self._sum_hpa / self._n
                self.ground_amsl_m = pressure_altitude_m(self.ground_hpa)
                self.done = math.isfinite(self.ground_hpa)
            return math.nan
        return pressure_altitude_m(press_hpa) - self.ground_amsl_m
