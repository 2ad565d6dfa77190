"""What the FTP tests share: requests built by hand from the spec's payload layout, an independent reader of
``param.pck`` (written from the format description, not from the packer), and the seeded fuzz payloads the unit
and the SITL fuzz tests send.

MAVLink FTP payload ("Payload Format", https://mavlink.io/en/services/ftp.html): seq u16, session u8, opcode u8,
size u8, req_opcode u8, burst_complete u8, padding u8, offset u32 (little-endian), then 239 data bytes.
"""

from __future__ import annotations

import struct

import numpy as np

HDR = "<HBBBBBBI"
HDR_LEN = 12
PAYLOAD_LEN = 251
ACK, NAK = 128, 129
OPEN_RO, READ, BURST, TERMINATE, RESET, LIST, CRC32 = 4, 5, 15, 1, 2, 3, 14
PARAM_PATH = b"@PARAM/param.pck"


def payload(seq: int, session: int, opcode: int, data: bytes = b"", offset: int = 0, size: int | None = None) -> bytes:
    """One request payload; ``size`` defaults to ``len(data)``."""
    size = len(data) if size is None else size
    return (struct.pack(HDR, seq & 0xFFFF, session, opcode, size, 0, 0, 0, offset) + data).ljust(PAYLOAD_LEN, b"\0")


def fields(body) -> dict:
    """The header fields of a payload, and ``data`` cut to its size."""
    raw = bytes(body)
    seq, session, opcode, size, req_opcode, burst_complete, _pad, offset = struct.unpack_from(HDR, raw)
    return {
        "seq": seq,
        "session": session,
        "opcode": opcode,
        "size": size,
        "req_opcode": req_opcode,
        "burst_complete": burst_complete,
        "offset": offset,
        "data": raw[HDR_LEN : HDR_LEN + size],
    }


def read_param_pck(data: bytes) -> tuple[int, int, int, list[tuple[str, float, float | None]]]:
    """(magic, num_params, total_params, [(name, value, default or None)]) of a packed parameter file.

    The format, as described: a 6-byte header (magic, num_params, total_params, u16 each); then entries, any zero
    bytes before an entry being pad; an entry is a type byte (low 4 bits type, 4 = float; high 4 bits flags, bit 0
    = a default follows), a name byte (low 4 bits: bytes shared with the previous name; high 4 bits: new bytes - 1),
    the new bytes, a float32 value, and a float32 default when flagged in a file whose magic is 0x671C."""
    assert len(data) >= 6, "shorter than the header"
    magic, num, total = struct.unpack("<3H", data[:6])
    assert magic in (0x671B, 0x671C), hex(magic)
    entries: list[tuple[str, float, float | None]] = []
    name = b""
    i = 6
    while i < len(data):
        if data[i] == 0:
            i += 1
            continue
        kind, flags = data[i] & 0x0F, data[i] >> 4
        shared, new = data[i + 1] & 0x0F, (data[i + 1] >> 4) + 1
        assert kind == 4, f"entry at {i}: type {kind}, not float"
        assert shared <= len(name), f"entry at {i} shares {shared} bytes of {name!r}"
        name = name[:shared] + data[i + 2 : i + 2 + new]
        i += 2 + new
        (value,) = struct.unpack("<f", data[i : i + 4])
        i += 4
        default = None
        if magic == 0x671C and flags & 1:
            (default,) = struct.unpack("<f", data[i : i + 4])
            i += 4
        assert i <= len(data), "entry runs past the end"
        entries.append((name.decode("ascii"), value, default))
    return magic, num, total, entries


def as_f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


# Paths a fuzzer tries: the served one, with good and bad queries, near misses, other autopilots' paths, junk.
PATHS = [
    PARAM_PATH,
    PARAM_PATH + b"?withdefaults=1",
    PARAM_PATH + b"?withdefaults=2",
    PARAM_PATH + b"?start=3&count=2",
    b"@PARAM",
    b"@PARAM/",
    b"/",
    b"@PARAM/param.pckx",
    b"@SYS/uarts.txt",
    b"/fs/microsd/log",
    b"../../etc/passwd",
    b"",
]


def fuzz_payloads(n: int, seed: int) -> list[bytes]:
    """``n`` FILE_TRANSFER_PROTOCOL payloads from a seeded generator: mostly well-framed requests of every opcode
    (and some ACK/NAK, unknown and random opcodes) with random sessions, sizes, offsets, paths and seqs; some
    fully random; some truncated (the tail zeroed, as MAVLink 2 restores a trimmed payload); some repeats."""
    rng = np.random.default_rng(seed)
    opcodes = list(range(17)) + [ACK, NAK, 127, 200, 255]
    out: list[bytes] = []
    for _ in range(n):
        kind = rng.random()
        if kind < 0.05 and out:
            out.append(out[-1])  # the same request again (a lost reply)
            continue
        if kind < 0.15:
            out.append(rng.integers(0, 256, PAYLOAD_LEN, dtype=np.uint8).tobytes())
            continue
        opcode = int(rng.choice(opcodes))
        session = int(rng.integers(0, 4)) if rng.random() < 0.8 else int(rng.integers(0, 256))
        data = PATHS[int(rng.integers(0, len(PATHS)))] if rng.random() < 0.8 else rng.bytes(int(rng.integers(1, 40)))
        size = len(data) if rng.random() < 0.6 else int(rng.integers(0, 256))
        offset = int(rng.choice([0, 0, int(rng.integers(0, 600)), 238, 239, 2**32 - 1, int(rng.integers(0, 2**32))]))
        body = bytearray(payload(int(rng.integers(0, 2**16)), session, opcode, data[:239], offset, size))
        if rng.random() < 0.1:
            cut = int(rng.integers(1, PAYLOAD_LEN))
            body[cut:] = bytes(PAYLOAD_LEN - cut)
        out.append(bytes(body))
    return out
