"""Opening a MAVLink link with pymavlink, one attempt at a time, and the wall-clock :class:`Deadline` that bounds
a session. The retrying is :meth:`gcs_scripts.client.VehicleClient.connect`'s, the one connect loop.
"""

from __future__ import annotations

import copy
import socket
import time

from pymavlink import mavutil

UDP_RCVBUF_BYTES = 4 << 20  # a UDP link's receive buffer (see open_link)
TCP_RCVBUF_BYTES = 1 << 18  # a TCP link's receive buffer, fixed (see open_link)


class Deadline:
    """A wall-clock budget: ``seconds`` counted from ``start`` (``time.monotonic()``; default: now)."""

    def __init__(self, seconds: float, start: float | None = None) -> None:
        self.seconds = seconds
        self.end = (time.monotonic() if start is None else start) + seconds

    def left(self) -> float:
        return max(0.0, self.end - time.monotonic())

    def sooner(self, margin_s: float) -> Deadline:
        """The same budget (``seconds`` unchanged, for messages) ending ``margin_s`` earlier."""
        early = copy.copy(self)
        early.end -= margin_s
        return early


def host_port(url: str) -> tuple[str, int]:
    """HOST and PORT of ``SCHEME:HOST:PORT``; ValueError saying what is wrong with it otherwise."""
    scheme, _, rest = url.partition(":")
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise ValueError(f"expected {scheme}:HOST:PORT")
    try:
        return host, int(port)
    except ValueError:
        raise ValueError(f"port {port!r} is not a number") from None


def retryable(url: str, exc: OSError) -> bool:
    """Whether a failed :func:`open_link` may succeed later: a TCP server not (yet) accepting, a refused connect.
    Anything else (a UDP port already bound, a bad address) will not get better by waiting."""
    return url.startswith("tcp:") or isinstance(exc, (ConnectionRefusedError, ConnectionResetError))


def _closed() -> None:
    """pymavlink's TCP link at EOF: raise, as it does for a reset, rather than return nothing for ever."""
    raise ConnectionAbortedError("the vehicle closed the TCP connection")


def open_link(url: str, source_system: int, source_component: int, connect_s: float):
    """One attempt at the pymavlink connection (``mavutil.mavfile``): OSError if it cannot be made now,
    ValueError for an address that is not one.

    For ``tcp:`` first a plain connect bounded by ``connect_s``: pymavlink's own connect has no time limit (an
    address that never answers would hold it for minutes) and would sleep a second between its own tries."""
    if url.startswith("tcp:"):
        addr = host_port(url)
        probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        probe.settimeout(max(0.05, connect_s))
        try:
            probe.connect(addr)
        finally:
            probe.close()
    conn = mavutil.mavlink_connection(
        url,
        source_system=source_system,
        source_component=source_component,
        dialect="ardupilotmega",
        autoreconnect=True,
        retries=0,
    )
    if url.startswith("tcp:"):
        conn.autoreconnect = False  # the client opens it again (VehicleClient._recv_match), within its budget
        conn.handle_eof = _closed
    sock = getattr(conn, "port", None)
    if isinstance(sock, socket.socket) and sock.type == socket.SOCK_STREAM:
        # A lockstep vehicle waits for a TCP client that cannot take more: a fixed buffer bounds what is queued for a
        # client that was busy, so its next command's answer is not behind minutes of telemetry (Linux would grow it
        # to megabytes while the client reads fast). Well above loopback's MSS (64 KiB): a window that shrinks
        # below it waits for TCP's persist timer instead of the reader.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, TCP_RCVBUF_BYTES)
    if isinstance(sock, socket.socket) and sock.type == socket.SOCK_DGRAM:
        # A lockstep vehicle at full speed sends thousands of messages a wall second; the default receive buffer
        # (208 KiB on Linux) overflows while a script is busy, and a COMMAND_ACK was lost that way in a CI run.
        # The kernel caps the request at net.core.rmem_max.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
    return conn
