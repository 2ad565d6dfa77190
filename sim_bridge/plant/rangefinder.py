"""Downward rangefinder model: distance to flat ground with seeded Gaussian noise, inside a min/max range.

The ground is flat at the home elevation and the vehicle stays level (vertical axis only), so the true distance
is the altitude above ground plus the sensor's mounting height. Outside [min_m, max_m] the sensor reports no
valid distance: the sim sends DISTANCE_SENSOR with ``current_distance`` above ``max_distance`` (or below
``min_distance``), which is how ArduPilot's MAVLink rangefinder backend and PX4 mark out-of-range readings.
Randomness comes only from the injected generator (the sim gives the rangefinder one of its own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .streams import normals


@dataclass(frozen=True)
class RangefinderConfig:
    """``max_m``/``min_m``: the valid range (m); ``noise_m``: sigma of the distance noise (m); ``rate_hz``: readings
    per second (the sim rounds it to a whole number of ticks); ``mount_m``: sensor height above the ground when
    landed (m)."""

    max_m: float = 8.0
    min_m: float = 0.05
    noise_m: float = 0.02
    rate_hz: float = 20.0
    mount_m: float = 0.1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_m) and 0.0 <= self.min_m < self.max_m and math.isfinite(self.max_m)):
            raise ValueError(f"RangefinderConfig: need 0 <= min_m < max_m, got {self.min_m!r}, {self.max_m!r}")
        if self.max_m > 600.0:
            raise ValueError(f"RangefinderConfig.max_m must be <= 600 (DISTANCE_SENSOR's uint16 cm), got {self.max_m}")
        if not (math.isfinite(self.noise_m) and self.noise_m >= 0.0):
            raise ValueError(f"RangefinderConfig.noise_m must be finite and >= 0, got {self.noise_m!r}")
        if not (math.isfinite(self.rate_hz) and 0.0 < self.rate_hz <= 500.0):
            raise ValueError(f"RangefinderConfig.rate_hz must be in (0, 500], got {self.rate_hz!r}")
        if not (math.isfinite(self.mount_m) and self.mount_m >= 0.0):
            raise ValueError(f"RangefinderConfig.mount_m must be finite and >= 0, got {self.mount_m!r}")


class Rangefinder:
    """``read(alt_m)`` gives the distance (m) the sensor measures now; NaN when out of range or ``failed``."""

    def __init__(self, rng: np.random.Generator, config: RangefinderConfig | None = None) -> None:
        self.rng = rng
        self._normal = normals(rng)
        self.config = config or RangefinderConfig()
        self.failed = False

    def read(self, alt_m: float) -> float:
        c = self.config
        # The draw happens whether or not the reading is valid, so the sequence after a range change is the same.
        noise = c.noise_m * self._normal() if c.noise_m > 0.0 else 0.0
        d = max(alt_m, 0.0) + c.mount_m + noise
        if self.failed or not c.min_m <= d <= c.max_m:
            return math.nan
        return d
