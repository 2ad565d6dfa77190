"""Readiness and dispatch for the lockstep loop: one epoll and a callback per descriptor, no selectors layer.

While it spins for the sim's next frame the lockstep loop polls continuously; the standard library's selectors
wrap every poll and every ready descriptor in Python objects, a cost the spin and each frame would pay. The
realtime loop keeps ``selectors.SelectSelector`` (its timeouts have microsecond resolution) and the same
``register`` / ``unregister`` calls.
"""

from __future__ import annotations

import select
from collections.abc import Callable
from typing import Any


class EpollDispatcher:
    def __init__(self) -> None:
        self._ep = select.epoll()
        self.callbacks: dict[int, Callable[[], None]] = {}  # fd -> what to run when it is readable
        self.poll = self._ep.poll  # poll(timeout_s) -> [(fd, events)]

    def register(self, fileobj: Any, _events: int, callback: Callable[[], None]) -> None:
        fd = fileobj.fileno()
        self._ep.register(fd, select.EPOLLIN)
        self.callbacks[fd] = callback

    def unregister(self, fileobj: Any) -> None:
        """KeyError for a descriptor never registered (as selectors raise); a closed one leaves quietly."""
        fd = fileobj.fileno()
        del self.callbacks[fd]
        try:
            self._ep.unregister(fd)
        except OSError:  # closed already: the kernel dropped it from the epoll set
            pass
