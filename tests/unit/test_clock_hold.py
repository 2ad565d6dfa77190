"""The lockstep clock's hold (autopilot/shell/clock_hold.py) on real loopback sockets: a TCP client's queue is kept
whole and waited for; an opted-in UDP client holds the clock from its first TIMESYNC answer and only within the
window; a client that takes nothing stops holding after the timeout, and the vehicle says so (text and log line);
one that reads again holds again; a TCP client that speaks TIMESYNC is held to a window of bytes, and one that stops
answering (busy elsewhere) is held by its socket alone after a moment."""

from __future__ import annotations

import socket
import threading
from types import SimpleNamespace

import pytest

from autopilot.shell.clock_hold import (
    MARK_FRAMES,
    TCP_MARK_BYTES,
    TCP_WINDOW_BYTES,
    WINDOW_FRAMES,
    ClockHold,
    SyncedUdpLink,
    frames_in,
)
from autopilot.shell.links import Endpoint, TcpClientLink
from autopilot.wire.dialect import codec

pytestmark = pytest.mark.unit

FRAME = bytes(range(256)) * 4  # 1 KiB: the link never looks inside


class FakeWall:
    """A wall clock that moves on by ``step_s`` each time it is read, so a timeout passes in a few polls."""

    def __init__(self, step_s: float) -> None:
        self.now, self.step_s = 100.0, step_s

    def __call__(self) -> float:
        self.now += self.step_s
        return self.now


def make_hold(step_s=0.0, timeout_s=5.0):
    texts, lines, marks = [], [], []
    hold = ClockHold(timeout_s, FakeWall(step_s), lambda link, n: marks.append((link, n)),
                     lambda sev, text: texts.append(text), lines.append)  # fmt: skip
    return hold, texts, lines, marks


@pytest.fixture
def tcp_pair():
    """(the vehicle's accepted socket, the client's socket with a small receive buffer, not read)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    client = socket.socket()
    client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    client.connect(srv.getsockname())
    sock, addr = srv.accept()
    srv.close()
    yield sock, addr, client
    client.close()


def fill(link, frames=4000):
    for _ in range(frames):
        link.write(FRAME)


def read_all(sock, n_bytes: int) -> int:
    sock.settimeout(10.0)
    n = 0
    while n < n_bytes and (data := sock.recv(1 << 20)):
        n += len(data)
    return n


def drain(sock) -> int:
    sock.setblocking(False)
    n = 0
    while True:
        try:
            data = sock.recv(1 << 20)
        except BlockingIOError:
            return n
        n += len(data)


def test_a_tcp_client_that_holds_the_clock_loses_nothing_and_is_waited_for(tcp_pair):
    sock, addr, client = tcp_pair
    hold, texts, lines, _ = make_hold()
    link = TcpClientLink(sock, addr)
    hold.attach(link)
    fill(link)
    assert link.tx_dropped == 0 and link.pending_bytes > 0 and link in hold.backlog
    # The client reads everything (in a thread, as a ground station would): the wait ends once the socket has taken
    # the queue, and nothing was lost.
    got = []
    reader = threading.Thread(target=lambda: got.append(read_all(client, 4000 * len(FRAME))))
    reader.start()
    hold.wait()
    reader.join(10.0)
    assert got == [4000 * len(FRAME)] and not link.pending_bytes and not hold.backlog and hold.stalls == 0
    hold.announce()
    assert texts == [] and lines == []


def test_without_the_hold_a_tcp_client_that_does_not_read_loses_whole_frames(tcp_pair):
    sock, addr, _client = tcp_pair
    link = TcpClientLink(sock, addr)  # realtime, or the hold off: the queue is bounded
    fill(link)
    assert link.tx_dropped > 0 and link.pending_bytes <= TcpClientLink.MAX_PENDING


def test_a_tcp_client_that_takes_nothing_holds_only_until_the_timeout_then_again_once_it_reads(tcp_pair):
    sock, addr, client = tcp_pair
    hold, texts, lines, _ = make_hold(step_s=0.5, timeout_s=2.0)
    link = TcpClientLink(sock, addr)
    hold.attach(link)
    fill(link)
    hold.wait()  # the fake wall clock runs past the timeout
    assert hold.stalls == 1 and not link.holding and not hold.backlog
    hold.announce()
    assert texts == [f"GCS {link.name} stalled: clock not held"]
    assert "took nothing for 2 s of wall time" in lines[0]
    fill(link, 1000)
    assert link.tx_dropped > 0  # no longer held: bounded, as without the hold
    drain(client)
    link.write(FRAME)  # the socket takes some again: the link holds again
    assert link.holding
    hold.announce()
    assert texts[-1] == f"GCS {link.name} reading: clock held" and "reads again" in lines[-1]


def test_a_tcp_client_that_spoke_and_fell_silent_holds_only_briefly(tcp_pair):
    sock, addr, _client = tcp_pair
    hold, texts, lines, _ = make_hold(step_s=0.5, timeout_s=2.0)
    link = TcpClientLink(sock, addr)
    hold.attach(link)
    hold.heard(link)  # a HEARTBEAT, then nothing: gone, as the GCS failsafe would judge it
    hold.wall_time.now += 3.0
    fill(link)
    hold.wait()
    assert hold.stalls == 1 and not link.holding
    hold.announce()
    assert "silent for 2 s and took nothing for 0.5 s" in lines[0]


class Drain:
    """Reads the client's socket in a thread until closed, so the vehicle's socket always takes what it is given."""

    def __init__(self, client) -> None:
        self.client, self.n = client, 0
        client.settimeout(0.05)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                self.n += len(self.client.recv(1 << 20))
            except TimeoutError:
                pass

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5.0)


def speaking_tcp_link(tcp_pair, step_s):
    """A held TCP link whose requests are frames on it, and the hold, its marks and a reader of the client's side."""
    sock, addr, client = tcp_pair
    client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)  # room for the windows here: not held by bytes
    hold, texts, lines, marks = make_hold(step_s=step_s, timeout_s=2.0)
    link = TcpClientLink(sock, addr)
    hold.attach(link)
    hold.mark = lambda lk, n: (marks.append(n), lk.write(FRAME))
    return hold, texts, link, marks, Drain(client)


def test_a_tcp_client_that_speaks_timesync_is_held_to_a_window_of_bytes(tcp_pair):
    """Its socket alone would let the vehicle run as far ahead as the client's receive buffer holds; once it answers,
    the clock waits while more than the window is unanswered, though the socket takes everything."""
    hold, texts, link, marks, drain = speaking_tcp_link(tcp_pair, step_s=0.0)  # no timeout
    try:
        fill(link, 64)
        hold.wait()
        assert marks == [] and link not in hold.backlog  # a client that never spoke TIMESYNC is not asked
        hold.timesync(SimpleNamespace(tc1=0, ts1=7), link)  # its own request
        hold.wait()
        assert marks == [64 * len(FRAME)]  # the bytes it was given before the request
        fill(link, TCP_MARK_BYTES // len(FRAME))
        hold.wait()
        assert marks[1] - marks[0] == TCP_MARK_BYTES + len(FRAME)  # every TCP_MARK_BYTES (its own frame counted)
        answer(hold, link, marks[1])
        answer(hold, link, link.written + 1)  # more than it was given: not an answer to us
        assert link.answering and link.acked == marks[1]
        fill(link, TCP_WINDOW_BYTES // len(FRAME))  # within the window (and the requests it carries): no wait
        assert link.written - link.acked > TCP_WINDOW_BYTES and link in hold.backlog
        served = []  # the answer to the latest request, read by the peers while the clock waits
        hold.serve = lambda lk: (served.append(lk.marked), answer(hold, lk, lk.marked))
        tcp_pair[2].send(b"answer")  # the link is readable: the peers would read the answer
        hold.wait()
        assert served and hold.stalls == 0 and hold.unanswered == 0 and link.written - link.acked <= TCP_WINDOW_BYTES
        assert not link.pending_bytes and texts == []
    finally:
        drain.close()


def test_a_tcp_client_that_stops_answering_is_held_by_its_socket_alone_after_a_moment(tcp_pair):
    hold, texts, link, marks, drain = speaking_tcp_link(tcp_pair, step_s=0.5)
    try:
        hold.timesync(SimpleNamespace(tc1=0, ts1=7), link)
        fill(link, 8)
        hold.wait()
        answer(hold, link, marks[-1])
        fill(link, 2 * TCP_WINDOW_BYTES // len(FRAME))
        hold.wait()  # no answer comes: busy elsewhere, no longer held to the window, not stalled (nothing is queued)
        assert hold.waits == 1 and hold.stalls == 0 and hold.unanswered == 1
        assert link.holding and not link.answering and link not in hold.backlog
        fill(link, 2 * TCP_WINDOW_BYTES // len(FRAME))
        hold.wait()  # waited for as long as its socket is full, no longer
        assert hold.unanswered == 1 and hold.stalls == 0 and not link.pending_bytes
        hold.announce()
        assert texts == []
        answer(hold, link, marks[-1])  # it answers again: the window holds it again
        assert link.answering
    finally:
        drain.close()


def test_at_exit_a_speaking_tcp_client_gets_its_queue_and_no_new_request(tcp_pair):
    """The autopilot closes its links after its .tlog: a request framed then would be logged to a closed file (a
    reboot in a suite run crashed that way)."""
    hold, _texts, link, marks, drain = speaking_tcp_link(tcp_pair, step_s=0.0)
    try:
        hold.timesync(SimpleNamespace(tc1=0, ts1=7), link)
        fill(link, 8)
        hold.wait()
        n = len(marks)
        fill(link, 2 * TCP_MARK_BYTES // len(FRAME))  # a request is due
        hold.close([link])
        assert len(marks) == n and not link.pending_bytes
    finally:
        drain.close()


@pytest.fixture
def udp_client():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock
    sock.close()


def behind_udp_link(udp_client):
    """An opted-in UDP link that has answered once and is now beyond its window: the hold, its texts, log lines and
    requests, and the link."""
    hold, texts, lines, marks = make_hold(step_s=0.5, timeout_s=2.0)
    link = SyncedUdpLink(Endpoint("udpout", "127.0.0.1", udp_client.getsockname()[1]), hold)
    hold.mark = lambda lk, n: (marks.append(n), lk.write(FRAME))
    for _ in range(MARK_FRAMES):
        link.write(FRAME)
    hold.wait()
    answer(hold, link, marks[-1])
    for _ in range(WINDOW_FRAMES + 1):
        link.write(FRAME)
    return hold, texts, lines, marks, link


def test_at_exit_an_opted_in_udp_client_gets_no_new_request_and_is_not_waited_for(udp_client):
    hold, _texts, _lines, marks, link = behind_udp_link(udp_client)
    assert link.behind and link in hold.backlog  # and a request due
    n = len(marks)
    hold.close([link])
    assert len(marks) == n and hold.waits == 0 and not hold.backlog


def answer(hold, link, ts1):
    hold.timesync(SimpleNamespace(tc1=12345, ts1=ts1), link)


def test_an_opted_in_udp_client_holds_from_its_first_answer_within_the_window(udp_client):
    hold, texts, _lines, marks = make_hold(step_s=0.5, timeout_s=2.0)
    link = SyncedUdpLink(Endpoint("udpout", "127.0.0.1", udp_client.getsockname()[1]), hold)
    hold.mark = lambda lk, n: (marks.append(n), lk.write(FRAME))  # the request is a frame on the link too
    for _ in range(MARK_FRAMES):
        link.write(FRAME)
    assert link in hold.backlog and not link.holding
    hold.wait()  # not holding yet: sends the request, does not wait
    assert marks == [MARK_FRAMES + 1] and hold.stalls == 0 and not link.holding
    answer(hold, link, marks[-1])
    assert link.holding
    answer(hold, link, link.frames + 1)  # more than it was given: not an answer to us
    assert link.acked == MARK_FRAMES + 1
    # Within the window the clock does not wait; beyond it, it waits for answers (served here as the peers would).
    for _ in range(WINDOW_FRAMES):
        link.write(FRAME)
    hold.serve = lambda lk: answer(hold, lk, lk.marked)
    udp_client.sendto(b"answer", link.sock.getsockname())  # the link is readable: the peers would read the answer
    hold.wait()
    assert hold.stalls == 0 and link.frames - link.acked <= WINDOW_FRAMES


def test_an_opted_in_udp_client_that_stops_answering_holds_only_until_the_timeout(udp_client):
    hold, texts, lines, marks, link = behind_udp_link(udp_client)
    n_marks = len(marks)
    hold.wait()  # no answer comes: the request is sent again while it waits, then the link stops holding
    assert len(marks) > n_marks + 1 and hold.stalls == 1 and not link.holding
    hold.announce()
    assert texts[-1] == f"GCS {link.name} stalled: clock not held" and "took nothing for 2 s" in lines[-1]
    answer(hold, link, marks[-1])
    assert link.holding


def test_an_opted_in_udp_client_counts_the_frames_of_a_batch_not_its_datagrams(udp_client):
    """A tick's telemetry is one datagram of many frames: the window and the requests' counts are in frames, so the
    client's socket never has to hold more than the window's frames."""
    mav = codec(1)
    plain = mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav)
    batch = plain * 5 + mav.statustext_encode(6, b"long enough to differ").pack(mav) + plain
    assert frames_in(batch) == 7 and frames_in(plain) == 1 and frames_in(FRAME) == 1
    hold, _texts, _lines, marks = make_hold(step_s=0.5, timeout_s=2.0)
    link = SyncedUdpLink(Endpoint("udpout", "127.0.0.1", udp_client.getsockname()[1]), hold)
    hold.mark = lambda lk, n: (marks.append(n), lk.write(plain))
    for _ in range(MARK_FRAMES // 7 + 1):
        link.write(batch)
    hold.wait()  # the request goes after the first MARK_FRAMES frames, with their count
    n = (MARK_FRAMES // 7 + 1) * 7
    assert marks == [n + 1] and link.frames == n + 1
    answer(hold, link, marks[-1])
    for _ in range(WINDOW_FRAMES // 7):
        link.write(batch)
    assert link.holding and not link.behind
    link.write(batch)  # beyond the window in frames, long before it in datagrams
    assert link.behind and link in hold.backlog
