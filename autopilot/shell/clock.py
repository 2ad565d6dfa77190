"""The wall clocks the shell reads, as one injected object, so loops and timers run on a fake clock in tests.

Vehicle time is not here: it comes from the sim's frames (:mod:`.simclock`).
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def monotonic(self) -> float:
        """Seconds on a steady clock: deadlines and peer timers."""
        ...

    def perf_counter(self) -> float:
        """Seconds on the finest clock: how long a tick's work or a task took."""
        ...

    def sleep(self, s: float) -> None:
        """Sleep ``s`` seconds (the realtime loop, to its deadline)."""
        ...


class SystemClock:
    """The process's own clocks."""

    monotonic = staticmethod(time.monotonic)
    perf_counter = staticmethod(time.perf_counter)
    sleep = staticmethod(time.sleep)


SYSTEM_CLOCK = SystemClock()
