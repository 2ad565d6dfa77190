"""The ground-station side of the process: its links (UDP out, UDP in, TCP clients), the TCP servers that accept
them, their registration in the loop's selector, and signing on every link.

A received message goes to ``on_message(msg, link)`` (the one inbound router, :mod:`.inbound`); a link that
closed (a TCP client that left) leaves the selector before its descriptor can be reused. In lockstep the links that
must not lose a message (every TCP client, and the UDP endpoints opted in) hold the clock (:mod:`.clock_hold`).
"""

from __future__ import annotations

import selectors
from collections.abc import Callable
from typing import Any

from autopilot.wire.signing import Signing

from .clock_hold import ClockHold, SyncedUdpLink
from .links import Endpoint, Link, TcpServer, UdpLink
from .streams import StreamTables


class Peers:
    def __init__(
        self,
        selector: Any,  # selectors.SelectSelector (realtime) or .dispatch.EpollDispatcher (lockstep)
        signing: Signing,
        mav: Any,
        links: list[Link],
        streams: StreamTables,
        on_message: Callable[[Any, Link], None],
        hold: ClockHold | None = None,
    ) -> None:
        self.sel = selector
        self.signing = signing
        self.mav = mav  # our outgoing codec: signed when a key is set
        self.links = links  # the live list: the outbox, the downlink and the rate tables share it
        self.streams = streams
        self.on_message = on_message  # the inbound router
        self.tcp_servers: list[TcpServer] = []
        self.hold = hold  # lockstep: the clock's hold (None: nobody holds it, as in realtime)
        if hold is not None:
            hold.serve, hold.links = self._readable, links
        signing.apply_outgoing(mav)

    def open(self, ep: Endpoint, sync: bool = False) -> None:
        """An endpoint; ``sync``: a UDP one whose client holds the clock (TCP clients always do, in lockstep)."""
        if ep.kind == "tcpin":
            srv = TcpServer(ep)
            self.tcp_servers.append(srv)
            self.sel.register(srv, selectors.EVENT_READ, lambda: self._accept(srv))
        elif sync and self.hold is not None:
            self._add(SyncedUdpLink(ep, self.hold))
        else:
            self._add(UdpLink(ep))

    def _add(self, link: Link) -> None:
        self.prune()  # a closed link must leave the selector before its descriptor is reused
        self.signing.apply_incoming(link.parser)
        self.streams.attach(link)
        self.links.append(link)
        self.sel.register(link, selectors.EVENT_READ, lambda: self._readable(link))

    def prune(self) -> None:
        """Forget links that closed (a TCP client that left, or one dropped while sending)."""
        for link in [lk for lk in self.links if lk.closed]:
            self.links.remove(link)
            try:
                self.sel.unregister(link)
            except (KeyError, ValueError):
                pass

    def _accept(self, srv: TcpServer) -> None:
        for link in srv.accept_all():
            if self.hold is not None:
                self.hold.attach(link)
            self._add(link)

    def _readable(self, link: Link) -> None:
        msgs = link.read()
        if msgs and self.hold is not None:
            self.hold.heard(link)
        for msg in msgs:
            self.on_message(msg, link)
        if link.closed:
            self.prune()

    def serve(self, timeout_s: float) -> bool:
        """Realtime: wait up to ``timeout_s`` for a peer and serve what arrived; False when none did."""
        try:
            ready = self.sel.select(timeout_s)
        except (OSError, ValueError):  # a link closed since it was last pruned: select(2) refuses its fd
            self.prune()
            return True
        for key, _ in ready:
            key.data()
        return bool(ready)

    def housekeeping(self) -> None:
        """Wall-clock task: drop closed links; say what the clock's hold has to say; keep the signing timestamp on
        the wall clock."""
        self.prune()
        if self.hold is not None:
            self.hold.announce()
        if self.signing.enabled:
            self.signing.apply_outgoing(self.mav)

    def set_signing_key(self, key: bytes) -> tuple[bool, str]:
        """SETUP_SIGNING (the caller refuses it while armed): the key applies to every link at once."""
        self.signing.set_key(key)
        self.signing.apply_outgoing(self.mav)
        for link in self.links:
            self.signing.apply_incoming(link.parser)
        return True, "Signing " + ("enabled" if self.signing.enabled else "disabled")

    def close(self) -> None:
        if self.hold is not None:
            self.hold.close(self.links)  # what the TCP clients still have queued
        for link in self.links:
            print(f"vtol-autopilot: link {link.name}: {link.tx_writes} writes, {link.tx_dropped} dropped")
            link.close()
        for srv in self.tcp_servers:
            srv.close()
