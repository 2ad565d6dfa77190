"""Machine slots: how many test workers fly at once on one machine, whichever suite they belong to.

Two checkouts' suites started together on a two-core machine run six xdist workers; a lockstep vehicle keeps a
core busy, so each worker's vehicle gets a third of one and the tests whose clients keep wall-clock timers (MAVSDK,
MAVProxy, the link failsafes) miss them. A slot is a lock file in the instance locks' folder: a worker holds one
while it runs a module's tests (a module's vehicle flies between its tests too) and gives it back at the module's
end, so at most :func:`machine_slots` modules of any suites run at the same time and the others wait at their
first test. The kernel frees a slot whose holder died, so a crashed suite never holds one.
"""

from __future__ import annotations

import fcntl
import os
from typing import IO

from . import instances
from .instances import try_lock

SLOTS_ENV = "VTOL_TEST_SLOTS"  # how many modules may run at once on the machine (0: no limit)


def machine_slots() -> int:
    """The machine's slots: ``VTOL_TEST_SLOTS`` if set (0: no limit), else one more than the usable cores (one
    suite's ``make test`` workers on two cores). A value that is not a count is refused in one line."""
    raw = os.environ.get(SLOTS_ENV, "").strip()
    if not raw:
        return len(os.sched_getaffinity(0)) + 1
    if not raw.isdigit():
        raise ValueError(f"{SLOTS_ENV}={raw!r}: give a whole number of modules at once (0: no limit)")
    return int(raw)


class MachineSlot:
    """One worker's slot: :meth:`take` (waits while every slot is held), :meth:`give_back`."""

    def __init__(self, slots: int, prefer: int = 0) -> None:
        self.slots, self.prefer = slots, prefer
        self._fh: IO[str] | None = None
        self.waited = False  # the last take found every slot held

    @property
    def held(self) -> bool:
        return self._fh is not None

    def take(self) -> None:
        """Hold a free slot, the preferred one first; with none free, wait on the preferred one (a blocking lock:
        the kernel wakes this worker when its holder gives it back or exits)."""
        if self._fh is not None or self.slots <= 0:
            return
        lock_dir = instances.LOCK_DIR
        lock_dir.mkdir(parents=True, exist_ok=True)
        order = [(self.prefer + i) % self.slots for i in range(self.slots)]
        for k in order:
            fh = try_lock(lock_dir / f"test-slot-{k}.lock")
            if fh is not None:
                self._fh, self.waited = fh, False
                return
        fh = open(lock_dir / f"test-slot-{order[0]}.lock", "w")
        fcntl.flock(fh, fcntl.LOCK_EX)
        self._fh, self.waited = fh, True

    def give_back(self) -> None:
        if self._fh is not None:
            self._fh.close()  # closing the file releases its lock
            self._fh = None
