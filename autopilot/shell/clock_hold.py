"""Lossless lockstep: the vehicle's clock waits for the ground stations that must not lose a message.

In lockstep the sim waits for the autopilot's reply, so the autopilot may wait too without changing the flight: a
held tick changes wall time only. Before it reads the sim's next frame, the tick calls :meth:`ClockHold.wait` when
a link that holds the clock cannot take more (the backlog is not empty; an empty backlog costs one truth test):

- **TCP** (every client of a ``tcpin`` endpoint, the vehicle's TCP port among them): what the socket does not take
  waits in the link's queue (:class:`.links.TcpClientLink`); the tick waits, in poll(2) on writability, until the
  socket has taken all of it.
- **TCP, answering:** the socket's buffers alone would let the vehicle run as far ahead as they hold (the client's
  receive buffer is its own: autotuned, megabytes on loopback, tens of vehicle seconds of telemetry). A wait that
  then reads up to "now" skips those seconds, and a state that lasted less went unseen (a failsafe's LAND, found by a
  suite run). So a TCP client that speaks TIMESYNC (its first request, as the project's client and MAVSDK send) is
  also sent a request after every ``TCP_MARK_BYTES`` bytes, whose ``ts1`` is the bytes written to it before the
  request; from its first answer the tick also waits while more than ``TCP_WINDOW_BYTES`` are unanswered. Bytes,
  not frames: TCP loses nothing, and a byte count costs nothing to keep. A client that reads answers within
  milliseconds; one that has not answered for ``TCP_ANSWER_S`` is busy elsewhere (a test running a tool against the
  same vehicle), and is held by its socket alone, as any TCP client is, until it answers again: the vehicle does not
  stand still for a client that is not reading, and loses nothing for it either.
- **UDP, opted in** (``--gcs-sync URL``, :class:`SyncedUdpLink`): UDP has no backpressure, so the client says how
  far it has read. After every ``MARK_FRAMES`` frames the vehicle sends a TIMESYNC request whose ``ts1`` is the
  number of frames it has written to the link, that request included; the client answers it as MAVLink asks
  (``tc1`` its own time, ``ts1`` echoed), which it can only do once it has read every frame before it. The tick
  waits while more than ``WINDOW_FRAMES`` frames are unanswered, re-sending the request while it waits (a lost
  request or answer). Frames, not datagrams, are counted (a tick's telemetry is one datagram of many frames), so the
  client's socket must hold ``WINDOW_FRAMES`` frames plus one tick's, in at most as many datagrams: Linux's
  default UDP receive buffer does. The link holds from the client's first answer.

A link that takes nothing for ``timeout_s`` of wall time while the clock waits for it stops holding it. A TCP client
that has spoken (a ground station's HEARTBEAT, anything) but has been silent for ``SILENT_S`` (two missed
heartbeats) is given only ``SILENT_GRACE_S`` to take something: one that neither reads nor speaks is gone, as the
GCS failsafe judges it (a script's idle client, say), and the vehicle does not stop for it. The vehicle says so (a
STATUSTEXT and a line in its log) and from then on treats the link as realtime does (a bounded queue, whole frames
dropped beyond it). Once it takes something again it holds again, and the vehicle says that too. The texts are said
by :meth:`ClockHold.announce` (a wall task), never from inside a link's write. While the clock waits, every link is
still read and answered: only vehicle time stands still.
"""

from __future__ import annotations

import select
import socket
from collections.abc import Callable
from typing import Any

from autopilot.core.records import Severity
from autopilot.wire.framing import Frame

from .links import NEVER, Endpoint, Link, TcpClientLink, UdpLink

DEFAULT_TIMEOUT_S = 5.0  # wall: how long a client that takes nothing holds the clock
MARK_FRAMES = 32  # a TIMESYNC request to an opted-in UDP client after this many frames
WINDOW_FRAMES = 128  # at most this many frames unanswered by an opted-in UDP client before the clock waits
SILENT_S = 2.0  # wall: a TCP client that spoke and has said nothing for this long is silent (two 1 Hz heartbeats)
SILENT_GRACE_S = 0.5  # wall: how long a TCP client silent for the timeout holds the clock without taking anything
MARK_RESEND_S = 0.05  # wall: while the clock waits, the request again this often (a lost request or answer)
# A TCP client's socket send buffer (Linux doubles it), fixed instead of autotuned (to a few MiB on loopback): the
# vehicle runs at most this far ahead of what the client has read, plus the client's own receive buffer. Small,
# because it fills with payload (a tick's telemetry is one write) and a client that was busy reads all of it before
# the answer to its next request.
TCP_SNDBUF_BYTES = 1 << 13
TCP_MARK_BYTES = 1 << 10  # a TIMESYNC request to an answering TCP client after this many bytes...
TCP_WINDOW_BYTES = 1 << 12  # ...and at most this many unanswered before the clock waits (a vehicle second or less)
TCP_ANSWER_S = 0.25  # wall: how long a full window waits for an answer (a client busy elsewhere does not answer)
CLOSE_FLUSH_S = 1.0  # wall: at exit, how long a TCP client that takes nothing may delay the close


def frames_in(buf: Frame) -> int:
    """The MAVLink frames in ``buf`` (the outbox's batch of whole frames); anything else counts as one."""
    n = i = 0
    size = len(buf)
    while i + 2 < size:
        if buf[i] == 0xFD:  # MAVLink 2: 10 header bytes, the payload, 2 CRC bytes, a 13-byte signature if signed
            i += 12 + buf[i + 1] + (13 if buf[i + 2] & 1 else 0)
        elif buf[i] == 0xFE:  # MAVLink 1: 6 header bytes, the payload, 2 CRC bytes
            i += 8 + buf[i + 1]
        else:
            break
        n += 1
    return max(n, 1)


class SyncedUdpLink(UdpLink):
    """A UDP link whose client answers TIMESYNC requests and so holds the clock (see the module docstring)."""

    def __init__(self, endpoint: Endpoint, hold: ClockHold) -> None:
        super().__init__(endpoint)
        self.hold: ClockHold = hold
        self.holding = False  # from the client's first answer
        self.frames = 0  # frames written to the link: what the requests count
        self.marked = 0  # the count the last request carried
        self.acked = 0  # the count the client's latest answer echoed: it has read that many frames
        self.marker_wall = 0.0
        self.progress_wall = 0.0  # when it last answered further, or began to lag

    def write(self, buf: Frame) -> None:
        writes = self.tx_writes
        super().write(buf)
        if self.tx_writes == writes:
            return  # nobody to send to
        before = self.frames
        n = self.frames = before + frames_in(buf)  # a tick's batch is one datagram of many frames
        if self.holding and n - self.acked > WINDOW_FRAMES >= before - self.acked:
            self.hold.lagging(self)
        elif n - self.marked >= MARK_FRAMES:
            self.hold.backlog.add(self)

    @property
    def behind(self) -> bool:
        return self.holding and self.frames - self.acked > WINDOW_FRAMES

    def answered(self, ts1: int) -> bool:
        """The client's answer to our request ``ts1``: True if it read further than it had said."""
        if not (self.acked < ts1 <= self.frames):
            return False
        self.acked = ts1
        return True


class ClockHold:
    """Collaborators: the timeout (wall s), the wall clock, a sender of TIMESYNC requests
    (``mark(link, count)``, through the outbox), the STATUSTEXT callable and the log line's printer."""

    def __init__(
        self,
        timeout_s: float,
        wall_time: Callable[[], float],
        mark: Callable[[Link, int], None],
        text: Callable[..., None],
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.timeout_s = timeout_s
        self.wall_time = wall_time
        self.mark = mark
        self.text = text
        self.log = log or (lambda line: print(line, flush=True))  # the autopilot's log (its stdout)
        self.backlog: set[Link] = set()  # the links the clock may have to wait for (their write adds them)
        self.serve: Callable[[Link], None] = lambda _link: None  # read a link's messages (set by the peers)
        self.links: list[Link] = []  # every ground-station link (the peers' live list): served while the clock waits
        self.notices: list[tuple[int, str, str]] = []  # (severity, STATUSTEXT, log line), said by announce()
        self.waits = 0  # ticks that waited
        self.waited_s = 0.0  # wall seconds spent waiting
        self.stalls = 0  # times a link stopped holding the clock
        self.unanswered = 0  # times a TCP client stopped answering within the timeout (held by its socket since)
        self.closing = False  # at exit only the TCP queues are waited for, and nothing new is sent (the tlog is shut)

    # -- what the links tell -------------------------------------------------------------------------
    def attach(self, link: Link) -> None:
        """A TCP client holds the clock from its connection on."""
        if isinstance(link, TcpClientLink):
            link.hold, link.holding = self, True
            link.progress_wall = self.wall_time()
            try:
                link.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, TCP_SNDBUF_BYTES)
            except OSError:
                pass

    def lagging(self, link: Any) -> None:
        """``link`` began to lag (a TCP queue that was empty, a UDP window just exceeded): its timeout starts now."""
        link.progress_wall = self.wall_time()
        self.backlog.add(link)

    def progress(self, link: Any) -> None:
        """``link`` took something: its timeout starts again, and a link that had stopped holding holds again."""
        link.progress_wall = self.wall_time()
        if not link.holding:
            self._resume(link)

    def heard(self, link: Link) -> None:
        """``link`` said something (the peers read it): a TCP client that speaks is alive."""
        if isinstance(link, TcpClientLink):
            link.heard_wall = self.wall_time()

    def _silent(self, link: Any, now: float) -> bool:
        """A TCP client that has spoken, but not for ``SILENT_S`` (or the timeout, if shorter)."""
        heard = getattr(link, "heard_wall", 0.0)
        return heard > 0.0 and now - heard >= min(SILENT_S, self.timeout_s)

    def _deadline(self, link: Any, now: float) -> float:
        """When the clock stops waiting for ``link`` unless it takes something first (a TCP client whose socket has
        taken everything: unless it answers)."""
        if isinstance(link, TcpClientLink) and not link.pending_bytes:
            return link.progress_wall + min(TCP_ANSWER_S, self.timeout_s)
        return link.progress_wall + (SILENT_GRACE_S if self._silent(link, now) else self.timeout_s)

    def _resume(self, link: Any) -> None:
        link.holding = True
        self.backlog.add(link)  # what it has queued is waited for from now on (the next tick settles it)
        self._notice(Severity.NOTICE, link, "reading: clock held", "reads again: the clock waits for it again")

    def timesync(self, msg: Any, link: Link | None) -> None:
        """A TIMESYNC on ``link``. An answer (``tc1`` set): an opted-in UDP client's or a TCP client's progress. A
        request: a TCP client that speaks TIMESYNC, whose stream the requests mark from now on."""
        if not isinstance(link, TcpClientLink):
            if msg.tc1 != 0 and isinstance(link, SyncedUdpLink) and link.answered(int(msg.ts1)):
                self.progress(link)  # the first answer too: from it on the link holds the clock
            return
        if link.hold is not self:
            return
        if msg.tc1 == 0:
            if not link.marking:
                link.marking, link.marked = True, link.written - TCP_MARK_BYTES  # a request is due
                self.backlog.add(link)  # its first request goes out before the next frame
        elif link.acked < int(msg.ts1) <= link.written:
            link.acked, link.answering = int(msg.ts1), True
            self._recheck(link)
            self.progress(link)

    def due(self, link: TcpClientLink) -> None:
        """``link``'s write reached its ``check_at``: a request is due, or its window is full (its timeout starts)."""
        if link not in self.backlog and self._tcp_behind(link):
            self.lagging(link)
        else:
            self.backlog.add(link)

    def _tcp_behind(self, link: TcpClientLink) -> bool:
        return link.answering and link.written - link.acked > TCP_WINDOW_BYTES and not self.closing

    @staticmethod
    def _recheck(link: TcpClientLink) -> None:
        """When ``link``'s writes next tell the hold: at its next request, or past its window."""
        at = link.marked + TCP_MARK_BYTES if link.marking else NEVER
        link.check_at = min(at, link.acked + TCP_WINDOW_BYTES + 1) if link.answering else at

    def _notice(self, severity: int, link: Link, text: str, line: str) -> None:
        self.notices.append((severity, f"GCS {link.name} {text}", f"vtol-autopilot: GCS {link.name} {line}"))

    def announce(self) -> None:
        """Wall task: say what happened to the links since the last call (STATUSTEXT and log line)."""
        notices, self.notices = self.notices, []
        for severity, text, line in notices:
            self.log(line)
            self.text(severity, text)

    # -- the wait ------------------------------------------------------------------------------------
    def wait(self) -> None:
        """Lockstep, before the next frame: until every link in the backlog has taken what it was given (TCP) or
        answered close enough (UDP), or has taken nothing for the timeout."""
        t0 = self.wall_time()
        waiting = self._settle(t0)
        if not waiting:
            return
        self.waits += 1
        while waiting:
            now = self.wall_time()
            for link in [lk for lk in waiting if now >= self._deadline(lk, now)]:
                self._expire(link, now)
                waiting.remove(link)
            if not waiting:
                break
            left_s = min(self._deadline(lk, now) for lk in waiting) - now
            self._poll(waiting, min(left_s, MARK_RESEND_S))
            waiting = self._settle(self.wall_time())
        self.waited_s += self.wall_time() - t0

    def _settle(self, now: float) -> list[Link]:
        """The links the clock must still wait for; on the way, the queues flushed and the requests sent."""
        out: list[Link] = []
        for link in list(self.backlog):
            if link.closed:
                self.backlog.discard(link)
            elif isinstance(link, TcpClientLink):
                if link.holding and link.flush():
                    self.progress(link)
                if link.marking and link.written - link.marked >= TCP_MARK_BYTES and not self.closing:
                    link.marked = link.written  # what the client has read once it answers this request
                    self.mark(link, link.marked)
                self._recheck(link)
                if link.holding and (link.pending_bytes or self._tcp_behind(link)):
                    out.append(link)
                else:
                    self.backlog.discard(link)
            elif self.closing:  # at exit a UDP client is not waited for
                self.backlog.discard(link)
            elif isinstance(link, SyncedUdpLink):  # requests go out whether or not it holds (its first answer)
                resend = link.behind and now - link.marker_wall >= MARK_RESEND_S
                if resend or link.frames - link.marked >= MARK_FRAMES:
                    self._mark(link, now)
                if link.behind:
                    out.append(link)
                else:
                    self.backlog.discard(link)
        return out

    def _mark(self, link: SyncedUdpLink, now: float) -> None:
        if not link.can_send:
            return
        link.marked = link.frames + 1  # the request counts itself
        link.marker_wall = now
        self.mark(link, link.marked)

    def _poll(self, links: list[Link], timeout_s: float) -> None:
        """Until a link waited for can take more (TCP) or any link has something to say, at most ``timeout_s``; what
        they said is read and handled, so the vehicle answers while its clock waits (commands, an opted-in client's
        answers, the HEARTBEATs that say a TCP client is alive)."""
        poller = select.poll()
        for link in self.links:
            if not link.closed and link not in links:
                poller.register(link.fileno(), select.POLLIN)
        for link in links:
            tcp = isinstance(link, TcpClientLink) and link.pending_bytes > 0  # (a full window waits for an answer)
            poller.register(link.fileno(), select.POLLIN | select.POLLOUT if tcp else select.POLLIN)
        ready = {fd for fd, ev in poller.poll(max(timeout_s, 0.0) * 1000.0) if ev & (select.POLLIN | select.POLLHUP)}
        for link in list(self.links) + [lk for lk in links if lk not in self.links]:
            if link.fileno() in ready and not link.closed:
                self.serve(link)

    def _expire(self, link: Any, now: float) -> None:
        """``link`` took nothing for its timeout: a TCP client that only did not answer is held by its socket alone
        until it answers again; anything else stalls."""
        if isinstance(link, TcpClientLink) and not link.pending_bytes:
            link.answering = False
            self._recheck(link)
            self.backlog.discard(link)
            self.unanswered += 1
            return
        self._stall(link, now)

    def _stall(self, link: Any, now: float) -> None:
        link.holding = False
        self.backlog.discard(link)
        self.stalls += 1
        why = (
            f"silent for {min(SILENT_S, self.timeout_s):g} s and took nothing for {SILENT_GRACE_S:g} s"
            if self._silent(link, now)
            else f"took nothing for {self.timeout_s:g} s"
        )
        self._notice(Severity.WARNING, link, "stalled: clock not held", f"{why} of wall time: no longer waited for")

    def close(self, links: list[Link]) -> None:
        """At exit: what the TCP clients still have queued, for as long as they keep taking it (CLOSE_FLUSH_S); then
        the hold's figures in the log."""
        self.timeout_s = min(self.timeout_s, CLOSE_FLUSH_S)
        self.closing = True
        for link in links:
            if isinstance(link, TcpClientLink) and link.holding and link.pending_bytes:
                self.backlog.add(link)
        self.wait()
        self.log(
            f"vtol-autopilot: clock held for ground stations: {self.waits} ticks, {self.waited_s:.3f} s of wall time, "
            f"{self.stalls} stalls, {self.unanswered} unanswered"
        )
