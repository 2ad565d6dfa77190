"""A UDP peer whose port refuses our datagrams (nobody listens: no QGroundControl on 14550) is passed over by
REST_WRITES writes, then asked again; a listener that comes later gets the stream with no gap in its sequence numbers
(autopilot.shell.links.UdpLink)."""

import select
import socket
import sys

import pytest

from autopilot.shell import links
from autopilot.shell.links import REST_S, REST_WRITES, Endpoint, UdpLink
from autopilot.shell.outbox import Outbox
from autopilot.wire.dialect import codec

pytestmark = [
    pytest.mark.unit,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the refusal is read through IP_RECVERR"),
]


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there now
    return port


def frames(n: int) -> list[bytes]:
    mav = codec(1)
    out = []
    for k in range(n):
        out.append(mav.local_position_ned_encode(k, 0.0, 0.0, -float(k), 0.0, 0.0, 0.1).pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return out


def listener(addr: tuple[str, int] = ("127.0.0.1", 0)) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(addr)
    s.settimeout(2.0)
    return s


def speak(sock: socket.socket, server: UdpLink) -> None:
    """``sock`` sends the server a frame, which the server reads (waiting 2 s at most): it is now its peer."""
    sock.sendto(frames(1)[0], server.sock.getsockname())
    select.select([server.sock], [], [], 2.0)
    assert len(server.read()) == 1 and server.can_send


def refused(link: UdpLink) -> None:
    """Waits (2 s at most) until the bounce is reported on the link's socket, then reads it as the loop would."""
    ready = select.select([link.sock], [], [link.sock], 2.0)
    assert ready != ([], [], []), "no ICMP report on the socket"
    assert link.read() == []


def test_a_refused_peer_rests_then_a_late_listener_gets_the_stream_without_a_gap():
    port = free_port()
    link = UdpLink(Endpoint("udpout", "127.0.0.1", port))
    bufs = frames(2 * REST_WRITES + 20)
    Outbox.to_link(bufs[0], link)  # the first datagram finds nobody
    refused(link)
    assert link.refusals == 1 and not link.can_send
    assert select.select([link.sock], [], [link.sock], 0.0) == ([], [], [])  # the report is gone: no busy loop
    seq = link.seq
    rx = listener(("127.0.0.1", port))  # a ground station starts listening
    for buf in bufs[1 : REST_WRITES + 1]:
        Outbox.to_link(buf, link)  # resting: not sent, and numbered for no one
    assert link.seq == seq and link.tx_writes == 1
    parser = codec(0)
    got = []
    for buf in bufs[REST_WRITES + 1 :]:
        Outbox.to_link(buf, link)
        got += parser.parse_buffer(rx.recv(300)) or []
    assert [m.time_boot_ms for m in got] == list(range(REST_WRITES + 1, len(bufs)))  # every one from the ask on
    assert all((b.get_seq() - a.get_seq()) % 256 == 1 for a, b in zip(got, got[1:]))
    assert got[0].get_seq() == seq  # the first number after the last one sent: no gap
    assert link.refusals == 1 and parser.total_receive_errors == 0
    rx.close()
    link.close()


def test_a_datagram_from_the_peer_ends_the_rest():
    rx = listener()
    server = UdpLink(Endpoint("udpin", "127.0.0.1", 0))
    speak(rx, server)  # a client speaks: the server's peer
    peer = rx.getsockname()
    rx.close()  # and goes away
    Outbox.to_link(frames(1)[0], server)
    refused(server)
    assert server.refusals == 1 and not server.can_send
    back = listener(peer)  # it comes back on the same port and speaks: no need to wait out the rest
    speak(back, server)
    back.close()
    server.close()


def test_a_listener_is_never_refused():
    rx = listener()
    link = UdpLink(Endpoint("udpout", "127.0.0.1", rx.getsockname()[1]))
    for buf in frames(300):
        Outbox.to_link(buf, link)
        assert rx.recv(300)
        assert link.read() == []
    assert link.refusals == 0 and link.tx_writes == 300 and link.can_send
    rx.close()
    link.close()


def test_paced_the_rest_ends_after_rest_s_of_wall_time(monkeypatch):
    now = [1000.0]
    monkeypatch.setattr(links.time, "monotonic", lambda: now[0])
    link = UdpLink(Endpoint("udpout", "127.0.0.1", free_port()))
    bufs = frames(4)
    Outbox.to_link(bufs[0], link)
    refused(link)
    Outbox.to_link(bufs[1], link)  # passed over: the rest has REST_WRITES - 1 writes to go
    now[0] += REST_S * 0.9
    Outbox.to_link(bufs[2], link)
    assert not link.can_send and link.tx_writes == 1
    now[0] += REST_S * 0.2  # a paced vehicle writes a dozen times a second: the wall time ends it first
    Outbox.to_link(bufs[3], link)  # the write that finds the rest over is itself passed over
    assert link.can_send and link.tx_writes == 1
    link.close()
