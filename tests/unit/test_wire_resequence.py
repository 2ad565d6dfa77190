"""Sequence numbers are per link: a frame that goes to one link only leaves no gap on another
(autopilot.wire.framing.resequence, and the outbox that numbers every link's frames)."""

import socket

import pytest

from autopilot.shell.links import Endpoint, UdpLink
from autopilot.shell.outbox import Outbox
from autopilot.wire.dialect import MAV, codec
from autopilot.wire.framing import frame_v2, protocol_version_frame, resequence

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
        Outbox.to_link(buf, a)
        assert rx_a.recv(300) == buf  # a got every frame: numbered as the vehicle numbered it
        if k % 3:  # b misses every third frame (sent to a only)
            Outbox.to_link(buf, b)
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
    Outbox.to_link(buf, link)
    assert rx.recv(300) == buf  # renumbering would break the signature
    rx.close()
    link.close()


def test_resequence_renumbers_unsigned_v2_frames_with_a_valid_crc():
    mav = codec(3)
    parser = codec(0)
    for msg in (
        mav.heartbeat_encode(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_GENERIC, 0, 0, 0),
        mav.local_position_ned_encode(5, 0.0, 0.0, -1.5, 0.0, 0.0, 0.0),
        mav.statustext_encode(6, b"renumbered"),
    ):
        mav.seq = 10
        buf = msg.pack(mav)
        for seq in (11, 0, 255):
            out = resequence(buf, seq)
            mav.seq = seq
            assert out == msg.pack(mav)  # what pymavlink packs with that number
            (m,) = parser.parse_buffer(out)
            assert m.get_seq() == seq
    assert parser.total_receive_errors == 0
    pv = protocol_version_frame(4, 3, 1, codec(3).signing)  # not in pymavlink's dialect, renumbered all the same
    assert resequence(pv, 9) == protocol_version_frame(9, 3, 1, codec(3).signing)


def test_resequence_keeps_signed_v1_and_unknown_frames():
    mav = codec(1)
    mav.signing.secret_key, mav.signing.sign_outgoing = bytes(range(32)), True
    signed = mav.heartbeat_encode(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_GENERIC, 0, 0, 0).pack(mav)
    v1 = codec(1).heartbeat_encode(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_GENERIC, 0, 0, 0)
    v1 = v1.pack(codec(1), force_mavlink1=True)
    unknown = frame_v2(0, 1, 1, 0xABCDEF, 0, b"\x01\x02")
    for buf in (signed, v1, unknown):
        assert resequence(buf, (buf[2] + 7) & 0xFF) == buf
        assert resequence(buf, 200) == buf
    same = frame_v2(42, 1, 1, 0, 50, b"\x00" * 9)
    assert resequence(same, 42) == same
