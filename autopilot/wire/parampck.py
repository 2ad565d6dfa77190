"""ArduPilot's packed parameter file, ``@PARAM/param.pck``, as MAVLink FTP serves it: bytes only.

The layout, read from ArduPilot's ``libraries/AP_Filesystem/AP_Filesystem_Param.cpp`` (its "packed format"
comment) and from the two readers that matter here, MAVProxy's ``modules/lib/param_ftp.py`` and QGroundControl's
``ParameterManager``; all integers little-endian:

- header, 6 bytes: ``uint16 magic`` (0x671B; 0x671C when default values are included), ``uint16 num_params``
  (entries in this file), ``uint16 total_params`` (parameters on the vehicle).
- each entry: a type byte (low nibble the AP_Param type, FLOAT = 4; high nibble flags, bit 0 "a default value
  follows the value"), a name byte (low nibble: how many leading bytes the name shares with the previous entry's,
  0..15; high nibble: how many bytes follow, minus one, 0..15), those name bytes, the value, then the default
  when flagged. Every parameter here is REAL32 on the wire (DESIGN.md section 5), so every entry is a FLOAT.

Readers skip zero bytes where an entry would start. ArduPilot uses them as pad so that no value straddles a
read block, because it packs lazily from the live values while a download runs and a re-read block must not
mix two packings. This file is packed once per FTP session from a snapshot and never changes under a reader,
so it carries no pad.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping

MAGIC = 0x671B
MAGIC_WITH_DEFAULTS = 0x671C
TYPE_FLOAT = 4  # AP_PARAM_FLOAT
FLAG_DEFAULT = 0x1  # flags bit 0: the entry's default follows its value
NAME_MAX = 16  # AP_MAX_NAME_SIZE, and the PARAM_VALUE param_id length
_COMMON_MAX = 15  # the name byte's low nibble
_HEADER = struct.Struct("<HHH")
_FLOAT = struct.Struct("<f")


def pack(values: Iterable[tuple[str, float]], defaults: Mapping[str, float] | None = None) -> bytes:
    """The file for ``values`` ((name, value) in the order to serve them), as REAL32 entries.

    With ``defaults`` (name -> default), the file is the ``withdefaults=1`` variant: magic 0x671C, and an entry
    whose value differs from its default (compared as REAL32) carries the default after the value, as ArduPilot
    does. Names must be 1..16 ASCII characters (the parameter table guarantees it); raises ``ValueError`` if not.
    """
    out = bytearray(_HEADER.size)
    previous = b""
    count = 0
    for name, value in values:
        raw = name.encode("ascii")
        if not 1 <= len(raw) <= NAME_MAX:
            raise ValueError(f"parameter name {name!r}: 1..{NAME_MAX} ASCII characters")
        common = _common_prefix(previous, raw)
        suffix = raw[common:]
        value_bytes = _FLOAT.pack(value)
        flags = 0
        default_bytes = b""
        if defaults is not None:
            default = _FLOAT.pack(defaults[name])
            if default != value_bytes:
                flags, default_bytes = FLAG_DEFAULT, default
        out.append(TYPE_FLOAT | flags << 4)
        out.append(common | (len(suffix) - 1) << 4)
        out += suffix + value_bytes + default_bytes
        previous = raw
        count += 1
    magic = MAGIC if defaults is None else MAGIC_WITH_DEFAULTS
    _HEADER.pack_into(out, 0, magic, count, count)
    return bytes(out)


def _common_prefix(previous: bytes, name: bytes) -> int:
    """Leading bytes ``name`` shares with ``previous``: at most 15 (a nibble), and never the whole name (at least
    one byte must follow, as the name byte's high nibble counts from one)."""
    limit = min(len(previous), len(name) - 1, _COMMON_MAX)
    n = 0
    while n < limit and previous[n] == name[n]:
        n += 1
    return n
