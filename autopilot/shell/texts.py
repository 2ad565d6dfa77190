"""STATUSTEXT's one way out of the shell: every text a service, the core or the process has for a ground station.

A refusal is said when it happens, right after the answer it explains (the COMMAND_ACK, the MISSION_ACK); the core's
events (a mode change, a takeoff, a failsafe) and the texts of start-up are said when the events task drains them.
Either way the text leaves through :meth:`Texts.say` and the outbox (which chunks and rate-limits it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from autopilot.core.records import Severity

from .downlink import Downlink
from .outbox import Outbox


class Texts:
    def __init__(self, outbox: Outbox, also: Callable[[str], None] | None = None) -> None:
        self.outbox = outbox
        self.also = also  # every text said, to the onboard log too (its MSG rows)
        self.pending: list[tuple[int, str]] = []  # said at the next flush (start-up warnings)

    def say(self, severity: int, text: str, rate_limited: bool = False) -> None:
        self.outbox.statustext(Severity(severity), text, rate_limited)
        if self.also is not None:
            self.also(text)

    def later(self, severity: int, text: str) -> None:
        self.pending.append((severity, text))


class Events:
    """The events task: the texts waiting, the core's events, and a new landed state at once.

    Collaborators: the flight core (its events and landed state), the texts and the downlink."""

    def __init__(self, core: Any, texts: Texts, downlink: Downlink) -> None:
        self.core = core
        self.texts = texts
        self.downlink = downlink
        self.landed_sent = core.state  # the landed state a ground station was last told of

    def flush(self) -> None:
        texts = self.texts
        for sev, text in texts.pending:
            texts.say(sev, text)
        texts.pending.clear()
        for sev, text in self.core.drain_events():
            texts.say(sev, text)
        state = self.core.state
        if state != self.landed_sent:
            # A new landed state goes out at once (EXTENDED_SYS_STATE), not at its stream's next slot: a ground
            # station sees the touchdown when the land detector does.
            self.landed_sent = state
            self.downlink.send_now("EXTENDED_SYS_STATE")
