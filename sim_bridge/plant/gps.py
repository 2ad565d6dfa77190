"""GPS receiver model: a fix at home whose altitude error is first-order Gauss-Markov noise, at 5 Hz.

The horizontal position is home (:mod:`autopilot.wire.instance`) exactly: the vehicle flies the vertical axis
only. The altitude above mean sea level is the truth plus an error e that follows, from one fix to the next,

    e_k+1 = a·e_k + sqrt(1 − a²)·σ·w_k,   a = exp(−Δt/τ),   w_k ~ N(0, 1)

(the discrete form of a first-order Gauss-Markov process: stationary standard deviation σ, autocorrelation
exp(−|lag|/τ)). A receiver's position solution is smoothed by its tracking loops and filter and its errors come
from slowly changing satellite geometry and atmospheric delays, so consecutive fixes are correlated over tens of
seconds rather than independent; τ sets that time. The first error is drawn from the stationary distribution.

Accuracy fields: HIL_GPS and GPS_RAW_INT carry eph/epv as the dilutions of precision × 100 (MAVLink common.xml),
which relate to the position error through the user-equivalent range error (UERE): σ_v = VDOP·UERE. With the
UERE fixed at ``UERE_M`` the VDOP follows from σ_v, and the HDOP is taken as ``HDOP_PER_VDOP`` of it (a typical
open-sky geometry: vertical errors larger than horizontal).

A fault (``vtol-sim --gps-fail-at``) is the loss of the satellites, what a receiver under an obstruction or
jamming reports: it keeps sending at its rate with fix type NO_FIX, no satellites and unknown accuracy.
``--gps-fail-silent`` instead stops the messages altogether (a receiver that died or lost its cable).
Randomness comes only from the injected generator (the sim gives the GPS one of its own, so the barometer's
sequence is the same with or without it).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from autopilot.wire.instance import HOME_LAT_E7, HOME_LON_E7

from .streams import normals

UERE_M = 1.25  # user-equivalent range error of a single-frequency receiver, m (one sigma)
HDOP_PER_VDOP = 0.6
FIX_NONE, FIX_3D = 1, 3  # GPS_FIX_TYPE_NO_FIX, GPS_FIX_TYPE_3D_FIX
UNKNOWN_U16 = 65535  # HIL_GPS: eph, epv, vel, cog unknown


@dataclass(frozen=True)
class GpsConfig:
    """``noise_m``: σ of the altitude error (m); ``tau_s``: its correlation time (s); ``rate_hz``: fixes per
    second (the sim rounds it to a whole number of ticks); ``satellites``: satellites used in a fix; ``delay_ms``:
    the receiver's latency, from the instant the fix describes to its report (rounded to whole ticks)."""

    noise_m: float = 1.5
    tau_s: float = 30.0
    rate_hz: float = 5.0
    satellites: int = 10
    delay_ms: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise_m) and self.noise_m >= 0.0):
            raise ValueError(f"GpsConfig.noise_m must be finite and >= 0, got {self.noise_m!r}")
        if not (math.isfinite(self.tau_s) and self.tau_s > 0.0):
            raise ValueError(f"GpsConfig.tau_s must be finite and > 0, got {self.tau_s!r}")
        if not (math.isfinite(self.rate_hz) and 0.0 < self.rate_hz <= 50.0):
            raise ValueError(f"GpsConfig.rate_hz must be in (0, 50], got {self.rate_hz!r}")
        if not 0 <= self.satellites <= 254:
            raise ValueError(f"GpsConfig.satellites must be 0..254, got {self.satellites!r}")
        if not (math.isfinite(self.delay_ms) and 0.0 <= self.delay_ms <= 1000.0):
            raise ValueError(f"GpsConfig.delay_ms must be in [0, 1000], got {self.delay_ms!r}")

    @property
    def epv(self) -> int:
        """VDOP × 100 for σ = ``noise_m`` (at least 1: a DOP of 0 is no geometry at all)."""
        return max(1, round(100.0 * self.noise_m / UERE_M))

    @property
    def eph(self) -> int:
        return max(1, round(HDOP_PER_VDOP * self.epv))


class GpsFixSample(NamedTuple):
    """One fix as HIL_GPS carries it: fix type, lat/lon (degE7), altitude AMSL (mm), eph/epv (DOP × 100),
    satellites."""

    fix_type: int
    lat_e7: int
    lon_e7: int
    alt_mm: int
    eph: int
    epv: int
    satellites: int


class GpsReceiver:
    """``read(alt_amsl_m, dt_s)`` gives the fix for the current tick (the caller asks only when one is due, every
    ``dt_s`` of sim time); None while ``silent``."""

    def __init__(self, rng: np.random.Generator, config: GpsConfig | None = None) -> None:
        self.rng = rng
        self._normal = normals(rng)
        self.config = config or GpsConfig()
        self.error_m = self.config.noise_m * self._normal()
        self._dt_s = math.nan  # the interval the coefficient below was worked out for
        self._a = self._b = 0.0
        self.failed = False  # fault: no satellites (NO_FIX reports)
        self.silent = False  # fault: no messages at all

    def read(self, alt_amsl_m: float, dt_s: float) -> GpsFixSample | None:
        c = self.config
        if dt_s != self._dt_s:
            self._dt_s = dt_s
            self._a = math.exp(-dt_s / c.tau_s)
            self._b = c.noise_m * math.sqrt(1.0 - self._a * self._a)
        # The error process runs on whether or not the fix is reported, so a fault does not change the draws after it.
        self.error_m = self._a * self.error_m + self._b * self._normal()
        if self.silent:
            return None
        if self.failed:
            return GpsFixSample(FIX_NONE, 0, 0, 0, UNKNOWN_U16, UNKNOWN_U16, 0)
        alt_mm = int(round((alt_amsl_m + self.error_m) * 1000.0))
        return GpsFixSample(FIX_3D, HOME_LAT_E7, HOME_LON_E7, alt_mm, c.eph, c.epv, c.satellites)


class DelayLine:
    """Reports held back by a latency, in order: ``push(due_k, item)``, then ``pop()`` once tick ``due_k`` has come
    (``due_k`` is the next one due, infinity when empty, so a tick without one pays a comparison)."""

    def __init__(self) -> None:
        self._items: deque = deque()
        self.due_k: float = math.inf

    def push(self, due_k: int, item: object) -> None:
        self._items.append((due_k, item))
        if len(self._items) == 1:
            self.due_k = float(due_k)

    def pop(self) -> Any:
        _k, item = self._items.popleft()
        self.due_k = self._items[0][0] if self._items else math.inf
        return item
