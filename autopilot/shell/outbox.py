"""Everything the autopilot sends to its ground stations goes through the :class:`Outbox`: framed with the
autopilot's identity and sequence number, counted, logged to the .tlog, and written to one link or all.

Frames are numbered here and nowhere else (MAVLink counts per channel): once when framed (``mav.seq``, the number the
.tlog shows), and per link when written, since a frame that went to one link only (a reply, a stream at another
rate) would look like a lost frame on the others. The .tlog-only frames of the log component count on its codec.

Handlers never hold a link: they get a :class:`Reply`, a callable that answers on the link the request came from
(or on every link, for a scripted command). STATUSTEXT is chunked here (MAVLink STATUSTEXT ``id``/``chunk_seq``)
and optionally rate-limited on the wall clock.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from autopilot.wire.framing import Frame, protocol_version_frame, resequence

from .links import Link

STATUSTEXT_REPEAT_S = 1.0  # wall: the same rate-limited text at most this often
STATUSTEXT_BYTES = 50  # STATUSTEXT.text is char[50]
BATCH_BYTES = 1200  # one datagram of a tick's telemetry: below an Ethernet MTU, so a real link does not fragment it


class Outbox:
    def __init__(
        self,
        mav: Any,
        links: list[Link],
        tlog: Any,
        vehicle_time: Callable[[], float],
        wall_time: Callable[[], float],
    ) -> None:
        self.mav = mav  # pymavlink codec with our identity: encodes, and carries the sequence number and signing
        self.links = links  # the live list of ground-station links
        self.tlog = tlog
        self.vehicle_time = vehicle_time
        self.wall_time = wall_time
        self._text_wall: dict[str, float] = {}
        self._text_id = 0

    # -- framing -------------------------------------------------------------------------------------
    def sent(self, buf: Frame) -> Frame:
        """Every frame we send, once framed with ``mav.seq``: count the sequence and log the frame."""
        self.mav.seq = (self.mav.seq + 1) % 256  # pymavlink's pack() leaves the sequence to send(); we count
        if self.tlog:
            self.tlog.write(buf, self.vehicle_time())
        return buf

    def pack(self, msg: Any) -> Frame:
        return self.sent(msg.pack(self.mav))

    def protocol_version(self) -> Frame:
        """PROTOCOL_VERSION (missing from pymavlink's dialects, so framed by hand), signed like every other frame
        when signing is on; counted and logged."""
        mav = self.mav
        return self.sent(protocol_version_frame(mav.seq, mav.srcSystem, mav.srcComponent, mav.signing))

    def log_only(self, buf: Frame, mav: Any, vehicle_time_s: float) -> None:
        """A frame for the .tlog alone, framed with ``mav`` (the log component's codec, its own sequence)."""
        self.tlog.write(buf, vehicle_time_s)
        mav.seq = (mav.seq + 1) % 256

    # -- sending -------------------------------------------------------------------------------------
    @staticmethod
    def to_link(buf: Frame, link: Link) -> None:
        """A framed (and counted) buffer on ``link``, with the link's next sequence number: an unsigned MAVLink 2
        frame framed with another number gets this link's and a new CRC; a signed frame keeps its number (the
        signature covers it). A link that cannot send now (UDP in before anyone spoke, a closed client) takes no
        number."""
        Outbox.to_link_many((buf,), link)

    @staticmethod
    def to_link_many(bufs: Sequence[Frame], link: Link) -> None:
        """Framed (and counted) buffers on ``link`` in one write, each numbered as :meth:`to_link` numbers it: one
        datagram on UDP (up to ``BATCH_BYTES``; more in as many as it takes), as ArduPilot packs a link's messages,
        so a tick's telemetry costs one system call instead of one per message."""
        if not link.can_send:
            link.passed_over()
            return
        seq = link.seq
        out: list[Frame] = []
        size = 0
        for buf in bufs:
            framed = buf if buf[4] == seq else resequence(buf, seq)
            seq = (seq + 1) & 0xFF
            if size + len(framed) > BATCH_BYTES and out:
                link.write(b"".join(out))
                out, size = [], 0
            out.append(framed)
            size += len(framed)
        link.seq = seq
        link.write(out[0] if len(out) == 1 else b"".join(out))

    def write(self, buf: Frame, link: Link | None = None) -> None:
        """A framed (and counted) buffer to ``link``, or to every link."""
        if link is not None:
            self.to_link(buf, link)
            return
        for lk in self.links:
            self.to_link(buf, lk)

    def send(self, msg: Any, link: Link | None = None) -> None:
        self.write(self.pack(msg), link)

    def broadcast(self, msg: Any) -> None:
        self.write(self.pack(msg))

    def reply_to(self, link: Link | None) -> Reply:
        return Reply(self, link)

    def statustext(self, severity: int, text: str, rate_limited: bool = False) -> None:
        if rate_limited:
            now = self.wall_time()
            if now - self._text_wall.get(text, -1e9) < STATUSTEXT_REPEAT_S:
                return
            self._text_wall[text] = now
            if len(self._text_wall) > 256:
                self._text_wall.clear()
        data = text.encode("utf-8", "replace")
        if len(data) <= STATUSTEXT_BYTES:
            self.broadcast(self.mav.statustext_encode(int(severity), data))
            return
        # Longer texts go out in 50-byte chunks sharing an id (MAVLink STATUSTEXT chunking).
        self._text_id = (self._text_id % 65535) + 1
        for i in range(0, len(data), STATUSTEXT_BYTES):
            chunk = data[i : i + STATUSTEXT_BYTES]
            self.broadcast(self.mav.statustext_encode(int(severity), chunk, self._text_id, i // STATUSTEXT_BYTES))


class Reply:
    """Answers one request: ``reply(msg)`` on the link it came from (every link when ``link`` is None);
    ``reply.frame(buf)`` for a frame built by hand (already counted by the outbox)."""

    __slots__ = ("outbox", "link")

    def __init__(self, outbox: Outbox, link: Link | None) -> None:
        self.outbox, self.link = outbox, link

    def __call__(self, msg: Any) -> None:
        self.outbox.send(msg, self.link)

    def frame(self, buf: Frame) -> None:
        self.outbox.write(buf, self.link)

    @property
    def mav(self) -> Any:
        """The encoder of our identity, to build the answer with."""
        return self.outbox.mav
