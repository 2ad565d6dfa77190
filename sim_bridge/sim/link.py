"""The sim's end of the sim link (DESIGN.md section 3): its socket, its peer, and the mailboxes a spinning pair
shares (:mod:`autopilot.wire.shm`).

The peer is the latest autopilot that knocked (HEARTBEAT) or answered. A peer that attached to the mailboxes (its
sim socket's port is written in them) takes its frames there and answers there; any other peer gets them by UDP.
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Callable

from autopilot.wire.shm import DOORBELL, Mailboxes, enabled

Addr = tuple[str, int]


class AutopilotEnd:
    """``mailboxes``: a spinning lockstep sim makes them when it is bound to a loopback address."""

    def __init__(self, sock: socket.socket, mailboxes: bool = False) -> None:
        host, port = sock.getsockname()[:2]
        self.sock = sock
        self.box = Mailboxes.create(port) if mailboxes and host.startswith("127.") and enabled() else None
        self.peer: Addr | None = None
        self.on_box = False  # the peer takes its frames from the mailboxes
        self.sent_at = 0.0  # wall time the current frame went out
        self.box_frames = 0  # frames that went through the mailboxes
        self.poller = select.poll()  # one fd: poll() directly, without the selectors layer (it runs every step)
        self.poller.register(sock, select.POLLIN)

    @classmethod
    def bind(cls, host: str, port: int, mailboxes: bool = False) -> AutopilotEnd:
        """The sim's socket on ``host:port`` (OSError when it cannot bind)."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            sock.bind((host, port))
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        return cls(sock, mailboxes)

    def set_peer(self, addr: Addr) -> None:
        self.peer = addr
        self.on_box = self._boxed(addr)

    def upgrade(self) -> None:
        """After a reply by UDP: the peer may have attached to the mailboxes since it knocked."""
        if self.box is not None and not self.on_box and self.peer is not None:
            self.on_box = self._boxed(self.peer)

    def _boxed(self, addr: Addr) -> bool:
        box = self.box
        if box is None or not addr[0].startswith("127.") or box.ap_port() != addr[1]:
            return False
        box.start_replies()
        return True

    def send(self, frame: bytes) -> None:
        peer = self.peer
        assert peer is not None
        box = self.box
        if self.on_box and box is not None and box.post_frame(frame):
            self.box_frames += 1
            if box.ap_sleeps():
                self.sock.sendto(DOORBELL, peer)
        else:
            self.sock.sendto(frame, peer)
        self.sent_at = time.monotonic()

    def resend(self, frame: bytes, after_s: float) -> bool:
        """The frame again by UDP when its reply is ``after_s`` late (lost frame or lost reply); never through the
        mailboxes, which lose nothing."""
        if self.peer is None or self.on_box or time.monotonic() - self.sent_at < after_s:
            return False
        self.sock.sendto(frame, self.peer)
        self.sent_at = time.monotonic()
        return True

    def take_reply(self) -> bytes | None:
        box = self.box
        return box.take_reply() if self.on_box and box is not None else None

    def spin_poll(self) -> Callable[[], object]:
        """The spin's poll: the socket; with mailboxes, the reply's word every time and the socket (a new
        autopilot's knock) one time in 16."""
        poll_now = self.poller.poll
        box = self.box
        if box is None:
            return lambda: poll_now(0)
        n = [0]

        def ready() -> object:
            if self.on_box and box.reply_waiting():
                return True
            n[0] += 1
            if n[0] & 15:
                return False
            return poll_now(0)

        return ready

    def sleep(self, timeout_s: float) -> object:
        """Wait in poll() up to ``timeout_s``; a peer on the mailboxes is told to ring (DOORBELL) meanwhile."""
        box = self.box
        if box is None or not self.on_box:
            return self.poller.poll(1000.0 * timeout_s)
        box.sim_sleeping(True)
        try:
            return True if box.reply_waiting() else self.poller.poll(1000.0 * timeout_s)
        finally:
            box.sim_sleeping(False)

    def close(self) -> None:
        if self.box is not None:
            self.box.close(unlink=True)
            self.box = None
        self.sock.close()
