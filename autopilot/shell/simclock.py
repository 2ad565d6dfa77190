"""The vehicle clock: sim time read from the sensor frames (DESIGN.md section 4).

In lockstep the vehicle time is the frame's sim time; a frame whose time equals the last one is a duplicate (the
sim lost our reply: answer again, never step twice); a time that goes backwards is a restarted sim, and the
vehicle clock goes on from where it was (it never runs backwards) while the core resets its estimator. A step's
``dt`` is clamped to a band around the nominal period, and each clamp is counted.
"""

from __future__ import annotations

from collections.abc import Callable

from .scheduler import LoopStats

DT_CLAMP = (0.25, 4.0)  # dt limits as multiples of the nominal period


class SimClock:
    def __init__(self, period_s: float, realtime: bool, stats: LoopStats, on_restart: Callable[[], None]) -> None:
        self.period_s = period_s
        self.realtime = realtime
        self.stats = stats
        self.on_restart = on_restart
        self.time_s = 0.0  # vehicle time of the current (or last) step
        self.last_us: int | None = None  # sim time of the last frame accepted
        self.offset_s = 0.0  # vehicle time minus sim time (moves on a sim restart, in lockstep)
        self._lo, self._hi = DT_CLAMP[0] * period_s, DT_CLAMP[1] * period_s

    def now(self) -> float:
        return self.time_s

    def accept(self, time_us: int) -> bool:
        """Duplicate and restart detection on the sim's clock; False for a duplicate."""
        last = self.last_us
        if last is not None:
            if time_us == last:
                return False
            if time_us < last:
                # Sim restarted: reset the estimator and our reference time; keep the vehicle clock monotonic.
                if not self.realtime:
                    self.offset_s = self.time_s + self.period_s - time_us / 1e6
                self.on_restart()
                self.last_us = None
        self.last_us = time_us
        return True

    def clamp(self, dt_s: float) -> float:
        lo, hi = self._lo, self._hi
        if dt_s < lo or dt_s > hi:
            self.stats.dt_clamps += 1
            return min(max(dt_s, lo), hi)
        return dt_s
