"""Sensor faults and the gust disturbance, scheduled on sim time (``vtol-sim --baro-fail-at`` and friends).

A frozen schedule and pure functions of sim time ``t_s``, so a seeded run gives the same faults at the same
ticks whatever the wall clock does. Each window is half-open, ``[at, at + for)``.
"""

from __future__ import annotations

from dataclasses import dataclass

from .dynamics import DisturbanceFn


@dataclass(frozen=True)
class SensorFaults:
    """``baro_fail_*``: the barometer gives no reading (NaN pressure) from ``baro_fail_at_s`` (None: never) for
    ``baro_fail_for_s``; ``baro_glitch_*``: ``baro_glitch_m`` is added to the barometer's altitude from
    ``baro_glitch_at_s`` (None: never) for ``baro_glitch_for_s``; ``gust_*``: an external vertical force of
    ``gust_n`` newtons (positive up; 0: none) from ``gust_at_s`` for ``gust_for_s``; ``gps_fail_*``: the GPS
    receiver loses its fix (NO_FIX, no satellites; or stops sending, ``gps_fail_silent``) from ``gps_fail_at_s``
    (None: never) for ``gps_fail_for_s``."""

    baro_fail_at_s: float | None = None
    baro_fail_for_s: float = 1e9
    baro_glitch_at_s: float | None = None
    baro_glitch_m: float = 20.0
    baro_glitch_for_s: float = 1.0
    gust_n: float = 0.0
    gust_at_s: float = 0.0
    gust_for_s: float = 1e9
    gps_fail_at_s: float | None = None
    gps_fail_for_s: float = 1e9
    gps_fail_silent: bool = False  # the receiver stops sending instead of reporting NO_FIX

    @property
    def baro_scheduled(self) -> bool:
        """Whether any barometer fault is scheduled (without one, the sim never asks :meth:`baro_at`)."""
        return self.baro_fail_at_s is not None or self.baro_glitch_at_s is not None

    def baro_at(self, t_s: float) -> tuple[bool, float]:
        """(failed, glitch offset in m) of the barometer at sim time ``t_s``."""
        fail_at, glitch_at = self.baro_fail_at_s, self.baro_glitch_at_s
        failed = fail_at is not None and fail_at <= t_s < fail_at + self.baro_fail_for_s
        in_glitch = glitch_at is not None and glitch_at <= t_s < glitch_at + self.baro_glitch_for_s
        return failed, self.baro_glitch_m if in_glitch else 0.0

    @property
    def gps_scheduled(self) -> bool:
        return self.gps_fail_at_s is not None

    def gps_at(self, t_s: float) -> tuple[bool, bool]:
        """(failed, silent) of the GPS receiver at sim time ``t_s``: in the window it has lost its satellites,
        and with ``gps_fail_silent`` it sends nothing at all."""
        at = self.gps_fail_at_s
        failed = at is not None and at <= t_s < at + self.gps_fail_for_s
        return failed, failed and self.gps_fail_silent

    def disturbance(self) -> DisturbanceFn | None:
        """The gust as the plant's ``disturbance(t_s) -> force_n``, or None without one. A closure over plain
        floats: the plant calls it at every RK4 stage."""
        if not self.gust_n:
            return None
        t0, t1, f = self.gust_at_s, self.gust_at_s + self.gust_for_s, self.gust_n
        return lambda t: f if t0 <= t < t1 else 0.0
