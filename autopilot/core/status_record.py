"""The core's status record (:class:`~autopilot.core.records.CoreStatus`), kept between ticks. What it is built from
changes rarely (a failsafe or fence breach, the baro zeroed, a mode, a rejected sample, the GPS fix, a parameter):
it is rebuilt only when that did, so a tick pays for one comparison."""

from __future__ import annotations

from collections.abc import Callable

from .records import CoreStatus


class StatusRecord:
    def __init__(self) -> None:
        self._key: tuple | None = None  # what the record was built from
        self._status: CoreStatus | None = None

    def get(self, key: tuple, build: Callable[[], CoreStatus]) -> CoreStatus:
        """The record for ``key``: the kept one, or ``build()`` when the key changed."""
        st = self._status
        if st is None or key != self._key:
            self._key = key
            st = self._status = build()
        return st
