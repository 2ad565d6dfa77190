"""A ``.tlog``'s frames indexed in one pass, and a message type's fields decoded for all its frames at once.

A tlog is a run of records: the time it was logged (µs since the Unix epoch, 8 bytes big-endian) and one MAVLink
frame, v1 or v2. pymavlink's file reader parses it byte by byte and decodes every message (15–25 µs each on a
2-core machine); a flight's tlog at the default rates holds a million messages in a few minutes of vehicle time.
Here the walk only reads each frame's length, then numpy gathers the headers, checks the CRCs (X.25 with the
message's CRC_EXTRA, as pymavlink checks them) and unpacks a type's payloads into columns, with the dialect's
field layout. A frame whose CRC fails is dropped, as pymavlink reports it as BAD_DATA.

:func:`index` raises :class:`Irregular` when the file is not a clean run of records (a marker that is neither
0xFD nor 0xFE): the caller reads such a file with pymavlink, which resynchronises. A last record cut short (the
vehicle still writing the file) ends the index.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

V2, V1 = 0xFD, 0xFE
_NUMPY = {"Q": "<u8", "q": "<i8", "I": "<u4", "i": "<i4", "H": "<u2", "h": "<i2", "B": "u1", "b": "i1"}
_NUMPY |= {"f": "<f4", "d": "<f8"}
CHUNK = 1 << 16  # frames gathered at once (a frame's bytes as int64 indices: a few MB per chunk)


class Irregular(ValueError):
    """The file is not a clean run of tlog records."""


@dataclass
class Frames:
    """Every record of a tlog: where its frame starts (the marker byte), its version, payload length, message id,
    sender, and the logged time in seconds (as pymavlink computes it: µs × 1e-6)."""

    data: np.ndarray  # the file's bytes
    start: np.ndarray
    v2: np.ndarray
    length: np.ndarray
    msgid: np.ndarray
    src: np.ndarray
    comp: np.ndarray
    t: np.ndarray

    def __len__(self) -> int:
        return len(self.start)

    def where(self, name: str) -> np.ndarray:
        """The record numbers of message ``name``, in file order."""
        return np.flatnonzero(self.msgid == _ID[name]) if name in _ID else np.empty(0, dtype=np.int64)

    def frame(self, k: int) -> bytearray:
        """Record ``k``'s frame, as pymavlink's ``decode`` takes it."""
        s = int(self.start[k])
        n = int(self.length[k]) + (12 if self.v2[k] else 8) + (13 if self.v2[k] and self.data[s + 2] & 1 else 0)
        return bytearray(self.data[s : s + n].tobytes())


_ID = {cls.msgname: msgid for msgid, cls in mavlink.mavlink_map.items()}


def _walk(data: bytes) -> list[int]:
    """The offsets of the whole records (a last one cut short, as in a tlog still being written, is left out, as
    pymavlink's reader stops at it): the only per-record Python, one length read each."""
    starts: list[int] = []
    add = starts.append
    i, end = 0, len(data)
    while i + 18 <= end:
        marker = data[i + 8]
        if marker == V2:
            n = 20 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        elif marker == V1:
            n = 16 + data[i + 9]
        else:
            raise Irregular(f"no MAVLink marker at byte {i + 8}")
        if i + n > end:
            break
        add(i)
        i += n
    return starts


def index(raw: bytes) -> Frames:
    data = np.frombuffer(raw, dtype=np.uint8)
    rec = np.asarray(_walk(raw), dtype=np.int64)
    s = rec + 8
    v2 = data[s] == V2
    id_v2 = data[s + 7] | (data[s + 8].astype(np.int64) << 8) | (data[s + 9].astype(np.int64) << 16)
    msgid = np.where(v2, id_v2, data[s + 5])
    src = np.where(v2, data[s + 5], data[s + 3])
    comp = np.where(v2, data[s + 6], data[s + 4])
    tusec = np.zeros(len(rec), dtype=np.uint64)
    for j in range(8):  # big-endian µs, a byte at a time (no N × 8 gather)
        tusec = (tusec << np.uint64(8)) | data[rec + j]
    return Frames(data, s, v2, data[s + 1].astype(np.int64), msgid, src, comp, tusec.astype(np.float64) * 1.0e-6)


def messages(path: str | Path, names: Iterable[str]) -> Iterator[Any]:
    """The tlog's messages of the types named, in file order, decoded by pymavlink, each with its logged time in
    ``_timestamp`` as pymavlink's own reader gives it; a frame whose CRC fails is skipped. Only those frames are
    decoded. A file that is not a clean run of records is read by pymavlink's reader (the same messages)."""
    names = tuple(names)
    try:
        frames = index(Path(path).read_bytes())
    except Irregular:
        yield from by_pymavlink(path, names)
        return
    for _k, msg in decoded(frames, names):
        yield msg


def by_pymavlink(path: str | Path, names: Iterable[str] | None = None) -> Iterator[Any]:
    """pymavlink's own reader, message by message: the types named, or every message (BAD_DATA too)."""
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", notimestamps=False)
    wanted = None if names is None else list(names)
    try:
        while (msg := conn.recv_msg() if wanted is None else conn.recv_match(type=wanted)) is not None:
            yield msg
    finally:
        conn.close()


def decoded(frames: Frames, names: Iterable[str]) -> Iterator[tuple[int, Any]]:
    """(record number, pymavlink message with ``_timestamp``) of the types named, in file order; CRC failures
    skipped."""
    mav = mavlink.MAVLink(None)
    for k in np.sort(np.concatenate([frames.where(name) for name in names])).tolist():
        try:
            msg = mav.decode(frames.frame(k))
        except mavlink.MAVError:  # a CRC that fails: pymavlink's BAD_DATA
            continue
        msg._timestamp = float(frames.t[k])
        yield k, msg


def _crc_ok(rows: np.ndarray, crc_extra: int, got: np.ndarray) -> np.ndarray:
    """X.25 (CRC-16/MCRF4XX) over each row's bytes and the message's CRC_EXTRA, against the frames' CRC."""
    crc = np.full(len(rows), 0xFFFF, dtype=np.uint32)
    for j in range(rows.shape[1] + 1):
        b = rows[:, j].astype(np.uint32) if j < rows.shape[1] else np.uint32(crc_extra)
        tmp = (b ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc == got


def _dtype(cls: Any) -> np.dtype:
    fields = []
    for name, code, n in zip(
        cls.ordered_fieldnames, cls.native_format.decode().lstrip("<"), cls.array_lengths, strict=True
    ):
        if code == "c":
            fields.append((name, f"S{max(n, 1)}"))
        else:
            fields.append((name, _NUMPY[code], (n,)) if n else (name, _NUMPY[code]))
    return np.dtype(fields)


def columns(frames: Frames, name: str, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Message ``name``'s fields for records ``rows``: (the records whose CRC holds, a structured array of their
    fields). MAVLink 2's trimmed trailing zeros are restored; a payload longer than the dialect's is cut, as
    pymavlink cuts it."""
    cls = mavlink.mavlink_map[_ID[name]]
    dt = _dtype(cls)
    out = np.zeros(len(rows), dtype=dt)
    keep = np.zeros(len(rows), dtype=bool)
    data = frames.data
    # One group per (MAVLink version, payload length): the same header size and byte count in every row.
    key = frames.length[rows] * 2 + frames.v2[rows]
    for k in np.unique(key).tolist():
        n, hdr = k // 2, 10 if k % 2 else 6
        group = np.flatnonzero(key == k)
        for c in range(0, len(group), CHUNK):
            sel = group[c : c + CHUNK]
            s = frames.start[rows[sel]]
            body = data[s[:, None] + np.arange(1, hdr + n + 2)]  # after the marker: header, payload, CRC
            got = body[:, -2].astype(np.uint32) | (body[:, -1].astype(np.uint32) << 8)
            payload = np.zeros((len(sel), dt.itemsize), dtype=np.uint8)
            m = min(n, dt.itemsize)
            payload[:, :m] = body[:, hdr - 1 : hdr - 1 + m]
            out[sel] = payload.view(dt)[:, 0]
            keep[sel] = _crc_ok(body[:, :-2], cls.crc_extra, got)
    return rows[keep], out[keep]
