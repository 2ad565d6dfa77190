"""The one inbound router: every message a ground-station link receives passes here once.

It writes the message to the .tlog (a SETUP_SIGNING's key never reaches the log), drops our own echo, keeps what is
addressed to us (our system and component, or broadcast), and hands it with a :class:`~.outbox.Reply` for its link
to the one handler its type has; the parameter protocol checks its own targets (PARAM_VALUE, requests for others).
No message's failure stops the loop: it is reported by a rate-limited STATUSTEXT.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from autopilot.core.records import Severity

from .links import Link
from .outbox import Outbox, Reply

MessageHandler = Callable[[Any, Reply], None]


class Inbound:
    """Collaborators: our identity (sysid, compid), the handlers by message type, the parameter protocol's handler
    (``handle(msg, reply, broadcast)``, for every other type), the outbox (replies and the failure's report), the
    .tlog (or None) and the vehicle clock (its timestamps)."""

    def __init__(
        self,
        ids: tuple[int, int],
        handlers: Mapping[str, MessageHandler],
        params: Callable[[Any, Reply, Callable[[Any], None]], object],
        outbox: Outbox,
        tlog: Any,
        vehicle_time: Callable[[], float],
    ) -> None:
        self.sysid, self.compid = ids
        self.handlers = dict(handlers)
        self.params = params
        self.outbox = outbox
        self.tlog = tlog
        self.vehicle_time = vehicle_time

    def receive(self, msg: Any, link: Link | None) -> None:
        """One message as received on ``link``."""
        if self.tlog and msg.get_type() != "SETUP_SIGNING":  # the key never reaches the log
            self.tlog.write(msg.get_msgbuf(), self.vehicle_time())
        try:
            self.handle(msg, self.outbox.reply_to(link))
        except Exception as exc:  # never let one bad message stop the loop
            self.outbox.statustext(Severity.ERROR, f"GCS msg {msg.get_type()}: {type(exc).__name__}", True)

    def for_us(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def handle(self, msg: Any, reply: Reply) -> None:
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
            return  # our own echo
        fn = self.handlers.get(msg.get_type())
        if fn is None:
            self.params(msg, reply, reply.outbox.broadcast)
        elif self.for_us(msg):
            fn(msg, reply)
