"""MAVLink 2 frames by hand: the one CRC, framing, renumbering, signing (MAVLink spec "Packet Serialization"
and "Message Signing"), byte for byte what pymavlink packs (tests/unit/test_wire_framing.py).

The hot messages (telemetry, the sim link) are framed here without building pymavlink objects.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Callable
from typing import Any, ClassVar

from fastcrc import crc16

from .dialect import CRC_EXTRA, PROTOCOL_VERSION_CRC_EXTRA, PROTOCOL_VERSION_ID

Frame = bytes | bytearray  # a frame as framed here (bytes) or by pymavlink (its pack() and get_msgbuf(): bytearray)

STX_V2 = 0xFD
IFLAG_SIGNED = 0x01  # incompat_flags bit 0: a 13-byte signature follows the CRC
HEADER_LEN = 10  # STX to the end of the 24-bit message id
_HEADER = struct.Struct("<BBBBBBBHB")  # STX, len, incompat, compat, seq, sysid, compid, msgid (24 bit)
_CRC = struct.Struct("<H")
_SPLIT_HEAD = struct.Struct("<BBB4xBH")  # STX, len, incompat, msgid's low byte and high 16 bits
_SIGN_HEAD = struct.Struct("<BQ")  # link id, timestamp (48 bit: the first 7 bytes are sent)

# CRC-16/MCRF4XX (X.25 as MAVLink uses it), initial 0xFFFF: crc16_mcrf4xx(data) or crc16_mcrf4xx(data, crc)
crc16_mcrf4xx = _mcrf4xx = crc16.mcrf4xx  # the one CRC (CRC-16/MCRF4XX, MAVLink's X.25): public, and local for speed
_BYTE = [bytes((i,)) for i in range(256)]  # CRC_EXTRA as the byte the CRC takes last, without building it
SplitSpec = tuple[bytes, int, struct.Struct, int]  # split_spec's: CRC_EXTRA's byte, full length, struct, its size
_UNKNOWN: SplitSpec = (b"", -1, struct.Struct(""), 0)  # an id split_v2 does not know: no payload length fits
_ZEROS = bytes(255)  # appended to a trimmed payload (the longest is 255 bytes)


def frame_v2(
    seq: int,
    sysid: int,
    compid: int,
    msgid: int,
    crc_extra: int,
    payload: bytes,
    incompat_flags: int = 0,
    trim: bool = True,
) -> bytes:
    """One MAVLink 2 frame, exactly as pymavlink packs it: trailing zero bytes of the payload dropped (not with
    ``trim`` False), no signature (``incompat_flags`` = IFLAG_SIGNED when :func:`sign_v2` appends one)."""
    if trim:
        payload = payload.rstrip(b"\0") or payload[:1]
    body = (
        _HEADER.pack(STX_V2, len(payload), incompat_flags, 0, seq, sysid, compid, msgid & 0xFFFF, msgid >> 16) + payload
    )
    return body + _CRC.pack(_mcrf4xx(body[1:] + _BYTE[crc_extra], 0xFFFF))


def fixed_framer(msgid: int, crc_extra: int, payload: struct.Struct) -> Callable[..., bytes]:
    """``framer(seq, sysid, compid, *fields)``: :func:`frame_v2` of ``payload.pack(*fields)``, in one pack, for a
    payload known to end in a non-zero byte (the caller's check: then no trailing zero is dropped, and the length is
    the struct's). For a message sent every tick."""
    frame = struct.Struct(_HEADER.format + payload.format.lstrip("<"))
    pack, plen, extra, crc_pack = frame.pack, payload.size, _BYTE[crc_extra], _CRC.pack
    lo, hi = msgid & 0xFFFF, msgid >> 16

    def framer(seq: int, sysid: int, compid: int, *fields: Any) -> bytes:
        body = pack(STX_V2, plen, 0, 0, seq, sysid, compid, lo, hi, *fields)
        return body + crc_pack(_mcrf4xx(body[1:] + extra, 0xFFFF))

    return framer


def split_v2(
    data: bytes, known: dict[int, SplitSpec], checked: bool = True
) -> list[tuple[int, tuple, int, int]] | None:
    """[(msgid, fields, start, end)] for a datagram made only of valid unsigned MAVLink 2 frames of ``known``
    ids, else None (the caller falls back to pymavlink). ``known`` is {msgid: :func:`split_spec`}: the payload,
    zero-filled to the struct's size, gives ``fields`` (the struct may cover only its head). ``checked=False``
    skips the CRCs, for bytes that never crossed a wire (the sim link's shared-memory mailboxes)."""
    # Every sim-link frame passes here: the header is read in one unpack (too few bytes for one raise), the CRC from
    # the frame's own two bytes, an unknown id gets a spec no payload length fits.
    if not checked:
        return _split_trusted(data, known)
    out = []
    off, n = 0, len(data)
    while off < n:
        try:
            stx, plen, incompat, id_lo, id_hi = _SPLIT_HEAD.unpack_from(data, off)
        except struct.error:
            return None
        msgid = id_lo | id_hi << 8
        extra, full, unpacker, size = known.get(msgid, _UNKNOWN)
        crc_at = off + HEADER_LEN + plen
        end = crc_at + 2
        if stx != STX_V2 or incompat or end > n or plen > full:
            return None
        if _mcrf4xx(data[off + 1 : crc_at] + extra, 0xFFFF) != data[crc_at] | data[crc_at + 1] << 8:
            return None
        if plen < size:  # trailing zeros trimmed: unpack_from reads the struct's size of the zero-filled payload
            fields = unpacker.unpack_from(data[off + HEADER_LEN : crc_at] + _ZEROS)
        else:
            fields = unpacker.unpack_from(data, off + HEADER_LEN)
        out.append((msgid, fields, off, end))
        off = end
    return out


def _split_trusted(data: bytes, known: dict[int, SplitSpec]) -> list[tuple[int, tuple, int, int]] | None:
    """:func:`split_v2` of bytes framed by our own framer that never crossed a wire: the header read byte by byte, no
    CRC; still None for anything else (a signed frame, an unknown id, a short buffer), which then goes the long way."""
    out = []
    off, n = 0, len(data)
    while off < n:
        if off + HEADER_LEN > n or data[off] != STX_V2 or data[off + 2]:
            return None
        plen, msgid = data[off + 1], data[off + 7] | data[off + 8] << 8 | data[off + 9] << 16
        spec = known.get(msgid)
        if spec is None:
            return None
        unpacker, size = spec[2], spec[3]
        crc_at = off + HEADER_LEN + plen
        end = crc_at + 2
        if end > n or plen > spec[1]:
            return None
        if plen < size:
            fields = unpacker.unpack_from(data[off + HEADER_LEN : crc_at] + _ZEROS)
        else:
            fields = unpacker.unpack_from(data, off + HEADER_LEN)
        out.append((msgid, fields, off, end))
        off = end
    return out


def split_spec(crc_extra: int, full_len: int, unpacker: struct.Struct) -> SplitSpec:
    """What :func:`split_v2` needs of one message: its CRC_EXTRA (as the byte the CRC takes last), the full payload
    length, and the struct giving its fields (with its size)."""
    return _BYTE[crc_extra], full_len, unpacker, unpacker.size


def resequence(buf: Frame, seq: int) -> Frame:
    """``buf`` (a frame) with sequence number ``seq``: an unsigned MAVLink 2 frame of a known id gets it and a
    new CRC; a signed frame keeps its number (the signature covers it), and so do MAVLink 1 and unknown ids."""
    if buf[0] != STX_V2 or buf[2] & IFLAG_SIGNED:
        return buf
    extra = CRC_EXTRA.get(buf[7] | (buf[8] << 8) | (buf[9] << 16))
    if extra is None:
        return buf
    end = HEADER_LEN + buf[1]
    body = buf[1:4] + _BYTE[seq] + buf[5:end]  # len to the end of the payload: what the CRC covers
    return _BYTE[STX_V2] + body + _CRC.pack(_mcrf4xx(body + _BYTE[extra], 0xFFFF)) + buf[end + 2 :]


def sign_v2(buf: Frame, signing: Any) -> Frame:
    """``buf`` (a frame with IFLAG_SIGNED set) with its signature: link id, 48-bit timestamp and the first 6
    bytes of SHA-256(key + frame + link id + timestamp). ``signing`` is a pymavlink codec's ``signing``
    (``secret_key``, ``link_id``, ``timestamp``); its timestamp advances by one, as pymavlink's does."""
    buf += _SIGN_HEAD.pack(signing.link_id, signing.timestamp)[:7]
    buf += hashlib.sha256(signing.secret_key + buf).digest()[:6]
    signing.timestamp += 1
    return buf


_PROTOCOL_VERSION = struct.Struct("<HHH8s8s").pack(200, 100, 200, bytes(8), bytes(8))  # MAVLink 2.0, hashes 0


def protocol_version_frame(seq: int, sysid: int, compid: int, signing: Any) -> Frame:
    """PROTOCOL_VERSION (version 200, min 100, max 200, no spec or library hash), signed when ``signing``
    (a pymavlink codec's) signs outgoing frames. Sent with its full payload (not trimmed), as always."""
    signed = signing.sign_outgoing and signing.secret_key is not None
    buf = frame_v2(
        seq,
        sysid,
        compid,
        PROTOCOL_VERSION_ID,
        PROTOCOL_VERSION_CRC_EXTRA,
        _PROTOCOL_VERSION,
        IFLAG_SIGNED if signed else 0,
        trim=False,
    )
    return sign_v2(buf, signing) if signed else buf


class WireSpec:
    """How pymavlink lays out one message class on the wire: id, CRC_EXTRA, the payload struct (wire order), the
    permutation from the encode argument order and, for a message with number arrays (BATTERY_STATUS's voltages,
    DISTANCE_SENSOR's quaternion), each field's array length in wire order (pymavlink packs an array's first n items).
    None from :meth:`of` for messages with a char array (a text: pymavlink encodes it)."""

    __slots__ = ("msgid", "crc_extra", "payload", "order", "arrays")
    _cache: ClassVar[dict] = {}

    def __init__(self, cls: Any) -> None:
        self.msgid, self.crc_extra, self.payload = cls.id, cls.crc_extra, cls.unpacker
        self.order = tuple(cls.fieldnames.index(n) for n in cls.ordered_fieldnames)
        lengths = tuple(int(n) for n in cls.array_lengths)
        self.arrays: tuple[int, ...] | None = lengths if any(lengths) else None

    @classmethod
    def of(cls, msg_cls: Any) -> WireSpec | None:
        try:
            return cls._cache[msg_cls]
        except KeyError:
            spec = cls(msg_cls) if "char" not in msg_cls.fieldtypes else None
            cls._cache[msg_cls] = spec
            return spec

    def pack(self, fields: tuple) -> bytes:
        """The payload of ``fields`` (encode order), untrimmed."""
        if self.arrays is None:
            return self.payload.pack(*[fields[i] for i in self.order])
        args: list[Any] = []
        for i, n in zip(self.order, self.arrays, strict=True):
            if n:
                args.extend(fields[i][:n])
            else:
                args.append(fields[i])
        return self.payload.pack(*args)

    def frame(self, seq: int, sysid: int, compid: int, fields: tuple) -> bytes:
        """The frame pymavlink's ``msg_cls(*fields).pack(mav)`` gives (unsigned, MAVLink 2)."""
        return frame_v2(seq, sysid, compid, self.msgid, self.crc_extra, self.pack(fields))


def extended_frame(
    spec: WireSpec, seq: int, sysid: int, compid: int, fields: tuple, extension: bytes, signing: Any
) -> Frame:
    """The frame of ``spec``'s message with ``fields`` (encode order) and ``extension`` appended to its payload:
    MAVLink 2 extension fields newer than the dialect (MAVLink spec "Message Extensions"). CRC_EXTRA covers only
    the base fields, so the seed is the dialect's; a receiver that knows fewer fields ignores the trailing bytes, one
    that knows them reads them. Trailing zeros trimmed; signed when ``signing`` (a pymavlink codec's) signs."""
    payload = spec.pack(fields) + extension
    signed = signing.sign_outgoing and signing.secret_key is not None
    buf = frame_v2(seq, sysid, compid, spec.msgid, spec.crc_extra, payload, IFLAG_SIGNED if signed else 0)
    return sign_v2(buf, signing) if signed else buf
