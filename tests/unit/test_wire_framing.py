"""autopilot.wire.framing against pymavlink and against the hand framing it replaced, byte for byte."""

import hashlib
import struct

import pytest
from pymavlink.generator.mavcrc import x25crc

from autopilot.wire.dialect import CRC_EXTRA, MAV, PROTOCOL_VERSION_ID, codec, msg_id, msg_name
from autopilot.wire.framing import IFLAG_SIGNED, crc16_mcrf4xx, frame_v2, protocol_version_frame, sign_v2

pytestmark = pytest.mark.unit

KEY = bytes(range(32))


def old_protocol_version(seq, sysid, compid, signing) -> bytes:
    """What Vehicle.send_protocol_version framed before autopilot.wire: x25crc and hashlib, by hand."""
    payload = struct.pack("<HHH8s8s", 200, 100, 200, bytes(8), bytes(8))
    signed = signing.sign_outgoing and signing.secret_key is not None
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0x01 if signed else 0, 0, seq, sysid, compid, 300, 0)
    crc = x25crc(header[1:] + payload)
    crc.accumulate(bytes([217]))
    buf = header + payload + struct.pack("<H", crc.crc)
    if signed:
        buf += struct.pack("<BQ", signing.link_id, signing.timestamp)[:7]
        buf += hashlib.sha256(signing.secret_key + buf).digest()[:6]
        signing.timestamp += 1
    return buf


def signed_codec(sysid=1, timestamp=123456789, link_id=0):
    m = codec(sysid)
    m.signing.secret_key, m.signing.sign_outgoing = KEY, True
    m.signing.link_id, m.signing.timestamp = link_id, timestamp
    return m


def test_the_dialect_names_protocol_version_once():
    assert PROTOCOL_VERSION_ID == 300 and CRC_EXTRA[300] == 217
    assert msg_id("PROTOCOL_VERSION") == 300 and msg_name(300) == "PROTOCOL_VERSION"
    assert msg_id("HEARTBEAT") == 0 and msg_name(0) == "HEARTBEAT" and msg_id("NO_SUCH") is None
    assert msg_name(MAV.MAVLINK_MSG_ID_SIM_STATE) == "SIM_STATE" and msg_name(2**24 - 1) is None
    assert all(CRC_EXTRA[mid] == cls.crc_extra for mid, cls in MAV.mavlink_map.items())


def test_crc_is_pymavlinks_x25():
    for data in (b"", b"\x00", b"123456789", bytes(range(256)) * 3):
        assert crc16_mcrf4xx(data) == x25crc(data).crc
        assert crc16_mcrf4xx(data[7:], crc16_mcrf4xx(data[:7])) == crc16_mcrf4xx(data)  # it continues a CRC


@pytest.mark.parametrize("seq", [0, 1, 255])
def test_protocol_version_unsigned_is_the_old_hand_frame(seq):
    mine, old = codec(7), codec(7)
    assert protocol_version_frame(seq, 7, 1, mine.signing) == old_protocol_version(seq, 7, 1, old.signing)
    assert len(protocol_version_frame(seq, 7, 1, mine.signing)) == 12 + 22  # full payload, not trimmed


@pytest.mark.parametrize("link_id,timestamp", [(0, 123456789), (3, 2**48 - 2)])
def test_protocol_version_signed_is_the_old_hand_frame(link_id, timestamp):
    mine, old = signed_codec(timestamp=timestamp, link_id=link_id), signed_codec(timestamp=timestamp, link_id=link_id)
    for seq in (5, 6):
        buf = protocol_version_frame(seq, 1, 1, mine.signing)
        assert buf == old_protocol_version(seq, 1, 1, old.signing)
        assert buf[2] == IFLAG_SIGNED and len(buf) == 12 + 22 + 13
    assert mine.signing.timestamp == old.signing.timestamp == timestamp + 2


def test_protocol_version_with_a_key_but_signing_off_is_unsigned():
    m = signed_codec()
    m.signing.sign_outgoing = False
    assert protocol_version_frame(0, 1, 1, m.signing)[2] == 0 and m.signing.timestamp == 123456789


def test_sign_v2_is_pymavlinks_signature_and_its_parser_accepts_it():
    ref = signed_codec(sysid=9, timestamp=987654321, link_id=2)
    mine = signed_codec(sysid=9, timestamp=987654321, link_id=2)
    cls = MAV.MAVLink_local_position_ned_message
    fields = (1234, 1.0, -2.0, -3.5, 0.0, 0.25, 0.0)
    for seq in range(3):
        ref.seq = seq
        want = cls(*fields).pack(ref)
        payload = cls.unpacker.pack(*[fields[cls.fieldnames.index(n)] for n in cls.ordered_fieldnames])
        buf = frame_v2(seq, 9, 1, cls.id, cls.crc_extra, payload, IFLAG_SIGNED)
        assert sign_v2(buf, mine.signing) == want
    assert mine.signing.timestamp == ref.signing.timestamp
    rx = codec(0)
    rx.signing.secret_key = KEY
    rx.signing.allow_unsigned_callback = lambda _mav, _mid: False
    (msg,) = rx.parse_buffer(want)
    assert msg.get_type() == "LOCAL_POSITION_NED" and msg.time_boot_ms == 1234
    # the same frame with another key is refused
    other = codec(0)
    other.signing.secret_key = bytes(32)
    other.signing.allow_unsigned_callback = lambda _mav, _mid: False
    assert [m.get_type() for m in other.parse_buffer(want) or []] in ([], ["BAD_DATA"])
