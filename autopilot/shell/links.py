"""MAVLink transports of the autopilot: UDP out, UDP in (reply to the latest sender), TCP server.

Each link owns a parser, so a frame split across reads or interleaved with another peer's never mixes.
Sending never raises: an unreachable peer is counted, not fatal (a GCS may come and go).
"""

from __future__ import annotations

import socket
import sys
import time
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlparse

from autopilot.wire.dialect import codec, parse_all
from autopilot.wire.framing import Frame

RECV_BYTES = 65535
# A UDP peer whose port refused a datagram (ICMP port unreachable: nobody listens there, e.g. no QGroundControl on
# 14550) is passed over by this many writes (about a second of vehicle time at the default streams: a tick's
# telemetry is one write) or for this long of wall time, whichever ends first, then asked again with the next write;
# a datagram from it ends the rest at once. In fast lockstep the writes end it (a few ms of wall time), paced or in
# realtime the wall time (a tool that starts listening hears the vehicle as soon as from its 10-Hz streams).
REST_WRITES = 12
REST_S = 0.1
_IP_RECVERR = getattr(socket, "IP_RECVERR", 11) if sys.platform.startswith("linux") else None
NEVER = 1 << 62  # a byte count no stream reaches


@dataclass(frozen=True)
class Endpoint:
    kind: str  # "udpout" | "udpin" | "tcpin"
    host: str
    port: int

    @property
    def url(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def parse_endpoint(text: str) -> Endpoint:
    """``udpout:HOST:PORT``, ``udpin:HOST:PORT``, ``tcpin:HOST:PORT`` (MAVProxy's spelling) or
    ``udp://HOST:PORT`` (= udpout), ``tcp://HOST:PORT`` (= tcpin). Raises ValueError with a usable message."""
    s = text.strip()
    if "://" in s:
        u = urlparse(s)
        kind = {"udp": "udpout", "udpout": "udpout", "udpin": "udpin", "tcp": "tcpin", "tcpin": "tcpin"}.get(u.scheme)
        host, port = u.hostname, u.port
    else:
        parts = s.split(":")
        if len(parts) != 3:
            raise ValueError(f"bad endpoint {text!r}: expected udpout:HOST:PORT, udpin:HOST:PORT or tcpin:HOST:PORT")
        kind, host = parts[0], parts[1]
        try:
            port = int(parts[2])
        except ValueError:
            port = None
        kind = kind if kind in ("udpout", "udpin", "tcpin") else None
    if kind is None or not host or port is None or not (0 < port < 65536):
        raise ValueError(f"bad endpoint {text!r}: expected udpout:HOST:PORT, udpin:HOST:PORT or tcpin:HOST:PORT")
    return Endpoint(kind, host, port)


class Link:
    """A message stream to one peer (or, for UDP in, the latest peer)."""

    def __init__(self, name: str, sock: socket.socket) -> None:
        self.name = name
        self.sock = sock
        self.parser = codec(0)
        self.rx_msgs = 0
        self.tx_msgs = 0
        self.tx_errors = 0
        self.tx_writes = 0  # writes to this link, each a frame or a tick's batch of them (sent, queued or dropped)
        self.tx_dropped = 0  # writes a full queue dropped (whole: the stream stays aligned on frames)
        self.seq = 0  # this link's MAVLink sequence number (MAVLink counts per channel): the outbox numbers
        self.closed = False
        self._fd = sock.fileno()  # kept after close, so a selector can still unregister the link
        self.streams: Any = None  # this link's telemetry rates (streams.Streams), set by the vehicle

    def fileno(self) -> int:
        return self._fd

    def read(self) -> list:
        """Everything available now, as parsed messages (never blocks)."""
        raise NotImplementedError

    @property
    def can_send(self) -> bool:
        return not self.closed

    def passed_over(self) -> None:
        """A write the outbox did not make because the link could not send (:attr:`can_send`)."""

    def write(self, buf: Frame) -> None:
        """One frame, numbered for this link by the outbox (:meth:`.outbox.Outbox.to_link`)."""
        raise NotImplementedError

    def close(self) -> None:
        self.closed = True
        try:
            self.sock.close()
        except OSError:
            pass

    def _parse(self, data: bytes) -> list:
        msgs = parse_all(self.parser, data)
        self.rx_msgs += len(msgs)
        return msgs


class UdpLink(Link):
    """UDP out (fixed peer, replies come back to our ephemeral port) or UDP in (bound; reply to latest sender)."""

    def __init__(self, endpoint: Endpoint) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        if endpoint.kind == "udpin":
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((endpoint.host, endpoint.port))
            self.peer = None
        else:
            sock.bind(("127.0.0.1" if endpoint.host.startswith("127.") else "0.0.0.0", 0))
            self.peer = (endpoint.host, endpoint.port)
        sock.setblocking(False)
        if _IP_RECVERR is not None:  # a refused datagram is reported on this unconnected socket too (ip(7))
            try:
                sock.setsockopt(socket.IPPROTO_IP, _IP_RECVERR, 1)
            except OSError:
                pass
        super().__init__(endpoint.url, sock)
        self.endpoint = endpoint
        self.rest = 0  # writes still to pass over, the peer's port having refused one
        self.rest_until = 0.0  # and the wall time (time.monotonic) the rest ends at the latest
        self.refusals = 0

    def read(self) -> list:
        out: list = []
        while True:
            try:
                data, addr = self.sock.recvfrom(RECV_BYTES)
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionRefusedError:  # an earlier datagram of ours found no one at the peer's port
                self._refused()
                continue
            except OSError:  # another ICMP report (host or network unreachable): its queued copy goes too
                self._drop_reports()
                return out
            if self.endpoint.kind == "udpin":
                self.peer = addr
            self.rest = 0  # someone is there
            out.extend(self._parse(data))

    @property
    def can_send(self) -> bool:
        """False while nobody has spoken (UDP in), and for the rest after a refusal (:data:`REST_WRITES`): the
        outbox then gives the link no sequence number, so a listener that comes later sees no gap."""
        return self.peer is not None and not self.rest

    def passed_over(self) -> None:
        if self.rest:
            self.rest = self.rest - 1 if time.monotonic() < self.rest_until else 0

    def write(self, buf: Frame) -> None:
        if self.peer is None:
            return
        self.tx_writes += 1
        try:
            self.sock.sendto(buf, self.peer)
            self.tx_msgs += 1
        except ConnectionRefusedError:
            self.tx_errors += 1
            self._refused()
        except OSError:
            self.tx_errors += 1  # EAGAIN, ENOBUFS, an unreachable network: counted, never fatal
            self._drop_reports()

    def _refused(self) -> None:
        """Nobody listens at the peer's port: rest, and drop the reports queued on the socket."""
        self.refusals += 1
        self.rest, self.rest_until = REST_WRITES, time.monotonic() + REST_S
        self._drop_reports()

    def _drop_reports(self) -> None:
        """Empty the socket's error queue (IP_RECVERR): a report left there keeps the socket readable in the loop's
        poll."""
        while True:
            try:
                self.sock.recvmsg(1, 1024, socket.MSG_ERRQUEUE)
            except OSError:
                return


class TcpClientLink(Link):
    """One accepted TCP client. What the socket does not take is kept and sent first next time. A client that holds
    the lockstep clock (:mod:`.clock_hold`) loses nothing: the tick waits until its queue is empty. Any other (in
    realtime, or one that stopped reading) never stalls the loop: its queue is bounded by ``MAX_PENDING`` bytes and
    whole frames are dropped beyond it, so the stream stays aligned on frame boundaries."""

    MAX_PENDING = 1 << 18
    HELD_MAX_PENDING = 1 << 24  # a guard only: the clock waits for a client that holds it long before this
    STALLED_MAX_PENDING = 1 << 14  # one that stopped holding it: little kept, so it reads current frames sooner

    def __init__(self, sock: socket.socket, addr) -> None:
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        super().__init__(f"tcp:{addr[0]}:{addr[1]}", sock)
        self._pending = bytearray()
        self.hold: Any = None  # the lockstep clock hold (.clock_hold.ClockHold) when this client may hold the clock
        self.holding = False
        self.progress_wall = 0.0  # wall: when the socket last took bytes from the queue, or the queue began
        self.heard_wall = 0.0  # wall: when the client last said something (0: never)
        # A client that speaks TIMESYNC gets the hold's requests in its stream and is held to a window of bytes
        # (.clock_hold, "TCP, answering"): the stream's byte counts, and when the hold must next look (``check_at``).
        self.written = 0  # bytes put in the stream (sent or queued, never dropped)
        self.marked = 0  # the count the hold's last request carried
        self.acked = 0  # the count the client's latest answer echoed: it has read that far
        self.marking = False  # it spoke TIMESYNC: the hold's requests mark its stream
        self.answering = False  # its answers hold it to the window
        self.check_at = NEVER  # ``written`` at which the write tells the hold (a request due, the window full)

    @property
    def pending_bytes(self) -> int:
        return len(self._pending)

    def read(self) -> list:
        out = []
        while not self.closed:
            try:
                data = self.sock.recv(RECV_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.close()
                break
            if not data:
                self.close()
                break
            out.extend(self._parse(data))
        return out

    def _send_some(self, data) -> int:
        try:
            return self.sock.send(data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:
            self.close()
            return 0

    def flush(self) -> int:
        """As much of the queue as the socket takes now; the bytes it took."""
        if not self._pending or self.closed:
            return 0
        sent = self._send_some(self._pending)
        del self._pending[:sent]
        return sent

    def _wrote(self, n: int) -> None:
        """``n`` bytes more in the stream; the hold is told when its ``check_at`` is reached."""
        self.written += n
        if self.written >= self.check_at:
            self.hold.due(self)

    def write(self, buf: Frame) -> None:
        if self.closed:
            return
        self.tx_writes += 1
        if self._pending:
            if self.flush() and self.hold is not None:
                self.hold.progress(self)
            if self._pending:
                cap = (
                    self.MAX_PENDING
                    if self.hold is None
                    else self.HELD_MAX_PENDING
                    if self.holding
                    else self.STALLED_MAX_PENDING
                )
                if len(self._pending) + len(buf) > cap:
                    self.tx_dropped += 1
                    return
                self._pending += buf
                self._wrote(len(buf))
                return
        sent = self._send_some(buf)
        self.tx_msgs += 1
        self._wrote(len(buf))
        if sent < len(buf) and not self.closed:
            self._pending += buf[sent:]
            if self.holding:
                self.hold.lagging(self)


class TcpServer:
    """Listening socket; ``accept_all`` returns new client links."""

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((endpoint.host, endpoint.port))
        self.sock.listen(8)
        self.sock.setblocking(False)

    def fileno(self) -> int:
        return self.sock.fileno()

    def accept_all(self) -> list[TcpClientLink]:
        out: list[TcpClientLink] = []
        while True:
            try:
                s, addr = self.sock.accept()
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out
            out.append(TcpClientLink(s, addr))

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
