"""Sequence numbers are per link: a frame that goes to one link only leaves no gap on another."""

import socket

import pytest

from autopilot.shell.links import Endpoint, UdpLink
from autopilot.wire.dialect import MAV, codec

pytestmark = pytest.mark.unit


def receiver():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(2.0)
    return s


def test_frames_sent_elsewhere_leave_no_gap_and_stay_valid():
    rx_a, rx_b = receiver(), receiver()
    a = UdpLink(Endpoint("udpout", "127.0.0.1", rx_a.getsockname()[1]))
    b = UdpLink(Endpoint("udpout", "127.0.0.1", rx_b.getsockname()[1]))
    mav = codec(1)
    parser = codec(0)
    seqs, values = [], []
    for k in range(600):  # the sequence wraps twice
        msg = mav.local_position_ned_encode(k, 0.0, 0.0, -float(k), 0.0, 0.0, 0.1)
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        a.write(buf)
        assert rx_a.recv(300) == buf  # a got every frame: numbered as the vehicle numbered it
        if k % 3:  # b misses every third frame (sent to a only)
            b.write(buf)
            for m in parser.parse_buffer(rx_b.recv(300)) or []:
                assert m.get_type() == "LOCAL_POSITION_NED"  # CRC checked: the renumbered frame is valid
                seqs.append(m.get_seq())
                values.append(m.time_boot_ms)
    assert values == [k for k in range(600) if k % 3]
    assert all((s2 - s1) % 256 == 1 for s1, s2 in zip(seqs, seqs[1:]))
    assert parser.total_receive_errors == 0
    for s in (rx_a, rx_b):
        s.close()
    a.close()
    b.close()


def test_signed_frames_keep_their_number():
    rx = receiver()
    link = UdpLink(Endpoint("udpout", "127.0.0.1", rx.getsockname()[1]))
    mav = codec(1)
    mav.signing.secret_key = bytes(range(32))
    mav.signing.sign_outgoing = True
    mav.seq = 77
    buf = mav.heartbeat_encode(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_GENERIC, 0, 0, 0).pack(mav)
    link.write(buf)
    assert rx.recv(300) == buf  # renumbering would break the signature
    rx.close()
    link.close()
