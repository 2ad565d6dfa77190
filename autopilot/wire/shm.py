"""The sim link's shared-memory mailboxes, for a lockstep pair that busy-waits for each other (DESIGN.md section 3).

A pair that spins (``--spin-us``, each process on a core of its own) spends most of a tick's link in the kernel: a
sendto() and a recv() a side, about 12 µs a round trip here, while a word written in memory both map reaches the
other core in well under one. So when the sim is bound to a loopback address and spins, it also creates
``/dev/shm/vtol-simlink-<uid>-<port>``: two one-slot mailboxes, its frames in one and the autopilot's replies in the
other, each the bytes of the datagram the UDP link would carry. An autopilot that spins attaches to it and writes
its sim socket's port into it; the sim sends its frames to the mailbox while its peer is that port, and the
autopilot answers through the mailbox each frame that came through it. Everything else stays on the sockets: the
knock (HEARTBEAT) that makes an autopilot the sim's peer, the frames and replies of a pair that does not spin, and
the wake-up of a side that stopped spinning and sleeps in poll(): it says so in the mailbox, and the other side
then also sends it a one-byte datagram (:data:`DOORBELL`). Nothing about a frame changes: the same bytes, in the
same order, on the same ticks, and the tlog records them as before.

A mailbox's writer stores the bytes, then their length, then the next sequence number; its reader takes the
datagram when the sequence number moves. Lockstep alternates the two, so a slot is never written while it is read.
``VTOL_SIM_SHM=off`` keeps both ends on UDP.
"""

from __future__ import annotations

import mmap
import os

MAGIC = 0x316D68536C6F7476  # b"vtolShm1", little-endian
# The header's 64-bit words.
W_MAGIC = 0
W_SIM_PID = 1  # the sim that made the file
W_AP_PORT = 2  # the sim socket's port of the autopilot attached (0: none)
W_SIM_SLEEPS = 3  # 1 while the sim sleeps in poll(): a frame for it needs a doorbell too
W_AP_SLEEPS = 4  # 1 while the autopilot sleeps in poll()
W_FRAME_SEQ = 5  # frames posted by the sim
W_FRAME_LEN = 6
W_REPLY_SEQ = 7  # replies posted by the autopilot
W_REPLY_LEN = 8
HEAD = 128  # bytes of header
BOX = 4096  # bytes a mailbox holds (a sensor frame is a few hundred)
FRAME_AT = HEAD
REPLY_AT = HEAD + BOX
SIZE = HEAD + 2 * BOX
DOORBELL = b"\0"  # the datagram that wakes a side sleeping in poll(); no MAVLink frame is one byte long
ENV = "VTOL_SIM_SHM"  # "off": both ends stay on UDP


def enabled() -> bool:
    return os.environ.get(ENV, "").lower() not in ("off", "0", "no") and os.path.isdir("/dev/shm")


def path_for(port: int) -> str:
    """The mailboxes' file of the sim on UDP ``port`` (per user: instance numbers are shared by a machine's users)."""
    return f"/dev/shm/vtol-simlink-{os.getuid()}-{port}"


class Mailboxes:
    """Both ends' view of the file: the sim :meth:`create` s it, an autopilot :meth:`attach` es to it."""

    def __init__(self, path: str, fd: int) -> None:
        self.path = path
        self.mm = mmap.mmap(fd, SIZE)
        self.ino = os.fstat(fd).st_ino
        os.close(fd)
        self.view = memoryview(self.mm)
        self.words = self.view[:HEAD].cast("Q")
        self.seen = [0] * (W_REPLY_LEN + 1)  # per sequence word: the number last taken
        self.seen[W_FRAME_SEQ] = self.words[W_FRAME_SEQ]
        self.seen[W_REPLY_SEQ] = self.words[W_REPLY_SEQ]
        self.port = 0  # the autopilot's end: its sim socket's port

    @classmethod
    def create(cls, port: int) -> Mailboxes | None:
        """The sim's end, on a new file (one a dead sim left on this port is replaced); None when it cannot."""
        path = path_for(port)
        try:
            os.unlink(path)
        except OSError:
            pass
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
            os.ftruncate(fd, SIZE)
        except OSError:
            return None
        box = cls(path, fd)
        box.words[W_SIM_PID] = os.getpid()
        box.words[W_MAGIC] = MAGIC
        return box

    @classmethod
    def attach(cls, sim_port: int, my_port: int) -> Mailboxes | None:
        """The autopilot's end, for its sim socket on ``my_port``; None when the sim has no mailboxes."""
        path = path_for(sim_port)
        try:
            fd = os.open(path, os.O_RDWR)
        except OSError:
            return None
        try:
            if os.fstat(fd).st_size != SIZE:
                os.close(fd)
                return None
            box = cls(path, fd)
        except (OSError, ValueError):
            return None
        if box.words[W_MAGIC] != MAGIC:
            box.close()
            return None
        box.port = my_port
        box.words[W_AP_PORT] = my_port
        return box

    def current(self) -> bool:
        """Whether the file is still the one mapped (a new sim on the port makes a new one)."""
        try:
            return os.stat(self.path).st_ino == self.ino
        except OSError:
            return False

    # -- the sim's end -------------------------------------------------------------------------------
    def ap_port(self) -> int:
        return int(self.words[W_AP_PORT])

    def start_replies(self) -> None:
        """Only replies posted from now on are taken (a new peer)."""
        self.seen[W_REPLY_SEQ] = self.words[W_REPLY_SEQ]

    def post_frame(self, buf: bytes) -> bool:
        """The frame into the autopilot's mailbox; False when it does not fit (then it goes by UDP)."""
        return self._post(FRAME_AT, W_FRAME_LEN, W_FRAME_SEQ, buf)

    def reply_waiting(self) -> bool:
        return self.words[W_REPLY_SEQ] != self.seen[W_REPLY_SEQ]

    def take_reply(self) -> bytes | None:
        return self._take(REPLY_AT, W_REPLY_LEN, W_REPLY_SEQ)

    def ap_sleeps(self) -> bool:
        return self.words[W_AP_SLEEPS] != 0

    def sim_sleeping(self, sleeping: bool) -> None:
        self.words[W_SIM_SLEEPS] = 1 if sleeping else 0

    # -- the autopilot's end -------------------------------------------------------------------------
    def owned(self) -> bool:
        """Whether this autopilot is still the one attached (a newer one takes the mailboxes over)."""
        return self.words[W_AP_PORT] == self.port

    def frame_waiting(self) -> bool:
        return self.words[W_FRAME_SEQ] != self.seen[W_FRAME_SEQ]

    def take_frame(self) -> bytes | None:
        return self._take(FRAME_AT, W_FRAME_LEN, W_FRAME_SEQ)

    def post_reply(self, buf: bytes) -> bool:
        return self._post(REPLY_AT, W_REPLY_LEN, W_REPLY_SEQ, buf)

    def sim_sleeps(self) -> bool:
        return self.words[W_SIM_SLEEPS] != 0

    def ap_sleeping(self, sleeping: bool) -> None:
        self.words[W_AP_SLEEPS] = 1 if sleeping else 0

    # -- both ----------------------------------------------------------------------------------------
    def _post(self, at: int, len_word: int, seq_word: int, buf: bytes) -> bool:
        n = len(buf)
        if n > BOX:
            return False
        words = self.words
        self.view[at : at + n] = buf
        words[len_word] = n  # the length, then the sequence number: the reader takes the datagram when it moves
        words[seq_word] = words[seq_word] + 1
        return True

    def _take(self, at: int, len_word: int, seq_word: int) -> bytes | None:
        """The datagram in a mailbox, once: None until its sequence number moves again."""
        words = self.words
        seq = words[seq_word]
        if seq == self.seen[seq_word]:
            return None
        self.seen[seq_word] = seq
        return bytes(self.view[at : at + words[len_word]])

    def close(self, unlink: bool = False) -> None:
        """Unmap; the sim's end also removes the file, while it is still its own."""
        if unlink and self.current():
            try:
                os.unlink(self.path)
            except OSError:
                pass
        self.words.release()
        self.view.release()
        self.mm.close()
