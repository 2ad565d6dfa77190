"""pymavlink codec set-up shared by the shell: the MAVLink 2 ardupilotmega dialect (common plus PID_TUNING).

No file or socket of its own.
"""

from __future__ import annotations

import os
import struct

os.environ.setdefault("MAVLINK20", "1")

from fastcrc import crc16  # noqa: E402  (pymavlink's own dependency: the same CRC-16/MCRF4XX it uses)
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402  (common + PID_TUNING etc.)

MAV = mavlink

_HEADER = struct.Struct("<BBBBBBBHB")  # STX, len, incompat, compat, seq, sysid, compid, msgid (24 bit)
_CRC = struct.Struct("<H")
_mcrf4xx = crc16.mcrf4xx


def frame_v2(seq: int, sysid: int, compid: int, msgid: int, crc_extra: int, payload: bytes) -> bytes:
    """One unsigned MAVLink 2 frame, exactly as pymavlink packs it (trailing zero bytes of the payload dropped)."""
    payload = payload.rstrip(b"\0") or payload[:1]
    body = _HEADER.pack(0xFD, len(payload), 0, 0, seq, sysid, compid, msgid & 0xFFFF, msgid >> 16) + payload
    return body + _CRC.pack(_mcrf4xx(body[1:] + bytes((crc_extra,)), 0xFFFF))


class WireSpec:
    """How pymavlink lays out one message class on the wire: id, CRC_EXTRA, the payload struct (wire order) and
    the permutation from the encode argument order. None from :meth:`of` for messages with array fields."""

    __slots__ = ("msgid", "crc_extra", "payload", "order")
    _cache: dict = {}

    def __init__(self, cls) -> None:
        self.msgid, self.crc_extra, self.payload = cls.id, cls.crc_extra, cls.unpacker
        self.order = tuple(cls.fieldnames.index(n) for n in cls.ordered_fieldnames)

    @classmethod
    def of(cls, msg_cls) -> WireSpec | None:
        try:
            return cls._cache[msg_cls]
        except KeyError:
            spec = cls(msg_cls) if not any(msg_cls.array_lengths) else None
            cls._cache[msg_cls] = spec
            return spec

    def frame(self, seq: int, sysid: int, compid: int, fields: tuple) -> bytes:
        """The frame pymavlink's ``msg_cls(*fields).pack(mav)`` gives (unsigned, MAVLink 2)."""
        return frame_v2(
            seq, sysid, compid, self.msgid, self.crc_extra, self.payload.pack(*[fields[i] for i in self.order])
        )


def codec(sysid: int, compid: int = mavlink.MAV_COMP_ID_AUTOPILOT1) -> mavlink.MAVLink:
    """A MAVLink 2 packer/parser with our identity; robust parsing turns bad bytes into BAD_DATA, never raises."""
    m = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    m.robust_parsing = True
    return m


def parse_all(parser: mavlink.MAVLink, data: bytes) -> list:
    """Every valid message in ``data``; corrupt or truncated frames are skipped (and counted by the parser)."""
    try:
        msgs = parser.parse_buffer(data)
    except Exception:  # pymavlink raises on some malformed payloads even with robust parsing
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        parser.have_prefix_error = False
        return []
    if not msgs:
        return []
    return [m for m in msgs if m.get_type() != "BAD_DATA"]


def protocol_version_frame(seq: int, sysid: int, compid: int, signing) -> bytes:
    """PROTOCOL_VERSION (id 300) is missing from pymavlink's generated dialects: frame it by hand,
    signed like every other frame when signing is on (MAVLink 2 frame and signature layout)."""
    import hashlib

    from pymavlink.generator.mavcrc import x25crc

    payload = struct.pack("<HHH8s8s", 200, 100, 200, bytes(8), bytes(8))
    signed = signing.sign_outgoing and signing.secret_key is not None
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0x01 if signed else 0, 0, seq, sysid, compid, 300, 0)
    crc = x25crc(header[1:] + payload)
    crc.accumulate(bytes([217]))  # CRC_EXTRA of PROTOCOL_VERSION
    buf = header + payload + struct.pack("<H", crc.crc)
    if signed:
        buf += struct.pack("<BQ", signing.link_id, signing.timestamp)[:7]
        buf += hashlib.sha256(signing.secret_key + buf).digest()[:6]
        signing.timestamp += 1
    return buf
