"""Busy-waiting with back-off, for the two ends of a lockstep link on cores of their own.

Pure policy: the caller passes its non-blocking poll and its clock. ``wait`` polls for up to ``budget_s``
and returns what the poll found (falsy when the budget ran out). After ``misses`` timeouts in a row (a paced
or stalled peer) it does not spin for the next ``backoff`` waits, so a peer that is slow on purpose costs
almost nothing. Used by the autopilot's and the sim's lockstep loops and by vtol-bench's ping-pong.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

SPIN_MISSES = 3  # busy-waits in a row that time out before backing off
SPIN_BACKOFF = 50  # waits without spinning after that


class SpinWait:
    def __init__(
        self, budget_s: float, clock: Callable[[], float], misses: int = SPIN_MISSES, backoff: int = SPIN_BACKOFF
    ) -> None:
        self.budget_s = budget_s
        self.clock = clock
        self.max_misses, self.backoff_waits = misses, backoff
        self._misses = 0
        self._backoff = 0

    def wait(self, poll: Callable[[], Any]) -> Any:
        """Poll until it returns something truthy or the budget runs out; returns the last poll result."""
        if self.budget_s <= 0.0:
            return None
        if self._backoff:
            self._backoff -= 1
            return None
        give_up = self.clock() + self.budget_s
        while not (ready := poll()):
            if self.clock() >= give_up:
                self._misses += 1
                if self._misses >= self.max_misses:
                    self._backoff, self._misses = self.backoff_waits, 0
                return ready
        self._misses = 0
        return ready
