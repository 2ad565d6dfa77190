"""The flight core's event queue: the STATUSTEXTs its parts report, in the order they happen.

Every part that reports is handed the one queue when it is built (an explicit collaborator, as the shell's services
are handed their text callback), so a tick's events keep the order of the decisions that raised them.
"""

from __future__ import annotations

from .records import Severity

TEXT_MAX = 50  # STATUSTEXT's text field


class Events:
    """``add(severity, text)`` from any part; ``drain()`` hands the queue over and starts a new one."""

    def __init__(self) -> None:
        self.queue: list[tuple[Severity, str]] = []

    def add(self, severity: Severity, text: str) -> None:
        self.queue.append((severity, text[:TEXT_MAX]))

    def drain(self) -> list[tuple[Severity, str]]:
        out, self.queue = self.queue, []
        return out
