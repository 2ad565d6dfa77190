"""ArduPilot's DataFlash binary log (``.bin``), written: bytes only.

The format, read from ArduPilot's ``libraries/AP_Logger/LogStructure.h`` and from the reader every tool uses,
pymavlink's ``DFReader.py`` (``DFReader_binary``); all integers little-endian, structures packed:

- every record: ``0xA3 0x95`` (HEAD_BYTE1, HEAD_BYTE2), a message type byte, then the message's fields in the
  order its format string gives, with no padding. A record's length is fixed by its format.
- FMT (type 128, LOG_FORMAT_MSG, ``BBnNZ``: Type, Length, Name, Format, Columns) defines every type, itself
  first; a reader knows only FMT before reading it. Length counts the 3 header bytes.
- UNIT (``QbZ``: TimeUS, Id, Label) and MULT (``Qbd``: TimeUS, Id, Mult) name the one-character unit and
  multiplier ids that FMTU (``QBNN``: TimeUS, FmtType, UnitIds, MultIds) gives per field of a type. DFReader
  resolves a FMTU against the UNIT and MULT records read before it, so they come first: FMT records, UNIT, MULT,
  FMTU, then the messages (ArduPilot writes them in this order at the start of a log).
- format characters (LogStructure.h "Format characters"): ``b B h H i I q Q`` integers, ``f`` float, ``d``
  double, ``n N Z`` char[4], char[16], char[64] (NUL-padded), ``c C`` int16/uint16 × 100, ``e E`` int32/uint32
  × 100, ``L`` int32 latitude/longitude × 1e7, ``M`` uint8 flight mode, ``a`` int16[32]. ``g`` (half float) is
  DFReader's only, never written by ArduPilot, and not offered here.

:class:`MessageFormat` packs one record from the values a reader gets back (metres for a ``c`` field, degrees for
``L``: the ×100 and ×1e7 are applied here), so what goes in is what DFReader returns.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

HEAD = b"\xa3\x95"
FMT_TYPE = 128  # LOG_FORMAT_MSG: "this must remain #128"
HEADER_BYTES = 3

# Format character -> (struct code, scale applied when writing; None: none).
FORMAT_CHARS: dict[str, tuple[str, float | None]] = {
    "a": ("32h", None),
    "b": ("b", None),
    "B": ("B", None),
    "h": ("h", None),
    "H": ("H", None),
    "i": ("i", None),
    "I": ("I", None),
    "q": ("q", None),
    "Q": ("Q", None),
    "f": ("f", None),
    "d": ("d", None),
    "n": ("4s", None),
    "N": ("16s", None),
    "Z": ("64s", None),
    "c": ("h", 100.0),
    "C": ("H", 100.0),
    "e": ("i", 100.0),
    "E": ("I", 100.0),
    "L": ("i", 1e7),
    "M": ("B", None),
}
STRING_CHARS = frozenset("nNZ")
INT_CHARS = frozenset("bBhHiIqQM")
_INT_RANGE = {
    "b": (-(2**7), 2**7 - 1), "B": (0, 2**8 - 1), "M": (0, 2**8 - 1),
    "h": (-(2**15), 2**15 - 1), "H": (0, 2**16 - 1), "c": (-(2**15), 2**15 - 1), "C": (0, 2**16 - 1),
    "i": (-(2**31), 2**31 - 1), "I": (0, 2**32 - 1), "e": (-(2**31), 2**31 - 1), "E": (0, 2**32 - 1),
    "L": (-(2**31), 2**31 - 1), "q": (-(2**63), 2**63 - 1), "Q": (0, 2**64 - 1),
}  # fmt: skip

# LogStructure.h log_Units and log_Multipliers: the ids this project's formats use (all SI base units but deg).
UNITS: dict[str, str] = {
    "-": "", "#": "instance", "A": "A", "b": "B", "d": "deg", "D": "deglatitude", "U": "deglongitude",
    "E": "rad/s", "G": "Gauss", "h": "degheading", "k": "deg/s", "i": "A.s", "J": "W.s", "m": "m", "n": "m/s",
    "o": "m/s/s", "O": "degC", "P": "Pa", "r": "rad", "S": "satellites", "z": "Hz",
    "s": "s", "v": "V", "w": "Ohm", "%": "%", "?": "UNKNOWN",
}  # fmt: skip
MULTS: dict[str, float] = {
    "-": 0.0, "?": 1.0, "2": 1e2, "1": 1e1, "0": 1e0, "A": 1e-1, "B": 1e-2, "C": 1e-3, "D": 1e-4, "E": 1e-5,
    "F": 1e-6, "G": 1e-7, "I": 1e-9, "!": 3.6, "/": 3600.0,
}  # fmt: skip


@dataclass(frozen=True)
class MessageFormat:
    """One message type: its id in this log, name (≤ 4 characters), format string, column labels, and per column a
    unit id (:data:`UNITS`) and a multiplier id (:data:`MULTS`)."""

    type_id: int
    name: str
    format: str
    columns: str  # comma-separated, as FMT carries them
    units: str
    mults: str
    _struct: struct.Struct = field(init=False, repr=False, compare=False)
    _prefix: bytes = field(init=False, repr=False, compare=False)
    # Per converted field (every one but f, d, a): its index, its scale (1.0 for none), whether it has one, its
    # integer range, whether it is a string. Worked out once here and kept in typed lists, so packing a row (the
    # onboard log's per-tick work) does no table lookups and, compiled, no boxing of the numbers it compares.
    _conv_index: list[int] = field(init=False, repr=False, compare=False)
    _conv_scale: list[float] = field(init=False, repr=False, compare=False)
    _conv_scaled: list[bool] = field(init=False, repr=False, compare=False)
    _conv_lo: list[int] = field(init=False, repr=False, compare=False)
    _conv_hi: list[int] = field(init=False, repr=False, compare=False)
    _conv_str: list[bool] = field(init=False, repr=False, compare=False)
    _arrays: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        labels = self.columns.split(",")
        if not (0 <= self.type_id <= 255) or not (1 <= len(self.name) <= 4) or not self.name.isascii():
            raise ValueError(f"{self.name!r}: type id 0..255 and a name of 1..4 ASCII characters")
        if len(self.format) > 16 or len(self.columns) > 64:
            raise ValueError(f"{self.name}: at most 16 fields and 64 characters of labels (FMT's n, N, Z)")
        if not (len(labels) == len(self.format) == len(self.units) == len(self.mults)):
            raise ValueError(f"{self.name}: one label, unit and multiplier per format character")
        bad = [c for c in self.format if c not in FORMAT_CHARS]
        bad += [u for u in self.units if u not in UNITS] + [m for m in self.mults if m not in MULTS]
        if bad:
            raise ValueError(f"{self.name}: unknown format, unit or multiplier ids {bad}")
        codes = "".join(FORMAT_CHARS[c][0] for c in self.format)
        object.__setattr__(self, "_struct", struct.Struct("<" + codes))
        object.__setattr__(self, "_prefix", HEAD + bytes((self.type_id,)))
        conv = [(i, c, FORMAT_CHARS[c][1]) for i, c in enumerate(self.format) if c not in "fda"]
        object.__setattr__(self, "_conv_index", [i for i, _c, _s in conv])
        object.__setattr__(self, "_conv_scale", [float(scale or 1.0) for _i, _c, scale in conv])
        object.__setattr__(self, "_conv_scaled", [scale is not None for _i, _c, scale in conv])
        object.__setattr__(self, "_conv_lo", [_INT_RANGE.get(c, (0, 0))[0] for _i, c, _s in conv])
        object.__setattr__(self, "_conv_hi", [_INT_RANGE.get(c, (0, 0))[1] for _i, c, _s in conv])
        object.__setattr__(self, "_conv_str", [c in STRING_CHARS for _i, c, _s in conv])
        object.__setattr__(self, "_arrays", "a" in self.format)
        if self.length > 255:
            raise ValueError(f"{self.name}: {self.length} bytes, FMT's Length is a uint8")

    @property
    def length(self) -> int:
        """The record's bytes, header included (FMT's Length)."""
        return HEADER_BYTES + self._struct.size

    @property
    def labels(self) -> list[str]:
        return self.columns.split(",")

    def pack(self, *values: Any) -> bytes:
        """One record from its field values in column order, as DFReader returns them: numbers for numeric fields
        (a scaled field's real value: metres for ``c``, degrees for ``L``), ``str`` or ``bytes`` for strings, 32
        integers for ``a``. A value out of its field's range is clamped, a non-finite one in an integer field is 0,
        so a record is always written."""
        vals = list(values)
        scales, scaled = self._conv_scale, self._conv_scaled
        los, his, strings = self._conv_lo, self._conv_hi, self._conv_str
        for j, i in enumerate(self._conv_index):
            v = vals[i]
            if strings[j]:
                vals[i] = v.encode("ascii", "replace") if isinstance(v, str) else bytes(v)
                continue
            lo, hi = los[j], his[j]
            if not scaled[j] and type(v) is int:
                vals[i] = lo if v < lo else hi if v > hi else v
                continue
            x = float(v) * scales[j]
            vals[i] = int(min(max(round(x), lo), hi)) if x - x == 0.0 else 0  # x - x is NaN for NaN and inf
        if self._arrays:
            flat: list = []
            for c, v in zip(self.format, vals, strict=True):
                flat.extend(v) if c == "a" else flat.append(v)
            vals = flat
        return self._prefix + self._struct.pack(*vals)

    def pack_exact(self, *values: Any) -> bytes:
        """:meth:`pack` for values already as the fields store them (integers in range, scaled fields scaled and
        rounded, no strings or arrays), converting nothing: for rows written often (the IMU's)."""
        return self._prefix + self._struct.pack(*values)


def clamp_int(c: str, v: float) -> int:
    """``v`` as an integer field of format character ``c`` stores it (rounded, clamped; 0 if not finite)."""
    if not math.isfinite(v):
        return 0
    lo, hi = _INT_RANGE[c]
    return int(min(max(round(v), lo), hi))


FMT = MessageFormat(FMT_TYPE, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", "-b---", "-----")
UNIT = MessageFormat(177, "UNIT", "QbZ", "TimeUS,Id,Label", "s--", "F--")
FMTU = MessageFormat(178, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds", "s---", "F---")
MULT = MessageFormat(179, "MULT", "Qbd", "TimeUS,Id,Mult", "s--", "F--")


def fmt_record(fmt: MessageFormat) -> bytes:
    return FMT.pack(fmt.type_id, fmt.length, fmt.name, fmt.format, fmt.columns)


def log_header(formats: Sequence[MessageFormat], time_us: int = 0) -> bytes:
    """The records a log starts with: FMT for FMT and the unit records, then for each of ``formats``; UNIT and
    MULT for every id used; a FMTU per format."""
    everything = [FMT, UNIT, FMTU, MULT, *formats]
    ids = [f.type_id for f in everything]
    if len(set(ids)) != len(ids):
        raise ValueError(f"duplicate type ids in {sorted(ids)}")
    names = [f.name for f in everything]
    if len(set(names)) != len(names):
        raise ValueError("duplicate message names")
    out = [fmt_record(f) for f in everything]
    used_units = sorted({u for f in everything for u in f.units})
    used_mults = sorted({m for f in everything for m in f.mults})
    out += [UNIT.pack(time_us, ord(u), UNITS[u]) for u in used_units]
    out += [MULT.pack(time_us, ord(m), MULTS[m]) for m in used_mults]
    out += [FMTU.pack(time_us, f.type_id, f.units, f.mults) for f in everything[1:]]
    return b"".join(out)


def records(fmt: MessageFormat, rows: Iterable[Sequence[object]]) -> bytes:
    """Many records of one type."""
    return b"".join(fmt.pack(*row) for row in rows)


# The messages this vehicle logs: ArduPilot's names, formats, labels, units and multipliers (LogStructure.h and the
# libraries' LogStructure.h files; CTUN from ArduCopter's Log.cpp), so MAVExplorer's, UAV Log Viewer's and Mission
# Planner's own graphs read them; type ids are this log's own (a reader learns them from FMT). XKV1 and SIMV are
# this project's: the vertical filter's figures that XKF1 has no column for, and the sim's truth above the field.
PID_LABELS = "TimeUS,Tar,Act,Err,P,I,D,FF,Dmod,SRate,Limit"
PARM = MessageFormat(64, "PARM", "QNff", "TimeUS,Name,Value,Default", "s---", "F---")
MSG = MessageFormat(65, "MSG", "QZ", "TimeUS,Message", "s-", "F-")
MODE = MessageFormat(66, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn", "s---", "F---")
EV = MessageFormat(67, "EV", "QB", "TimeUS,Id", "s-", "F-")
ERR = MessageFormat(68, "ERR", "QBB", "TimeUS,Subsys,ECode", "s--", "F--")
BARO = MessageFormat(
    69, "BARO", "QBffcfIffB", "TimeUS,I,Alt,Press,Temp,CRt,SMS,Offset,GndTemp,Health", "s#mPOnsmO-", "F-00B0C?0-"
)
GPS = MessageFormat(
    70,
    "GPS",
    "QBBIHBcLLeffffB",
    "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U",
    "s#-s-S-DUmnhnh-",
    "F--C-0BGGB000--",
)
BAT = MessageFormat(
    71, "BAT", "QBfffffcf", "TimeUS,Instance,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res", "s#vvAiJOw", "F-000!/?0"
)
RFND = MessageFormat(72, "RFND", "QBCBB", "TimeUS,Instance,Dist,Stat,Orient", "s#m--", "F-B--")
CTUN = MessageFormat(
    73,
    "CTUN",
    "Qffffffefffhh",
    "TimeUS,ThI,ABst,ThO,ThH,DAlt,Alt,BAlt,DSAlt,SAlt,TAlt,DCRt,CRt",
    "s----mmmmmmnn",
    "F----00B000BB",
)
PIDA = MessageFormat(74, "PIDA", "QfffffffffB", PID_LABELS, "s----------", "F----------")
XKF1 = MessageFormat(
    75,
    "XKF1",
    "QBccCfffffffccce",
    "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ,OH",
    "s#ddhnnnnmmmkkkm",
    "F-BBB0000000BBBB",
)
XKV1 = MessageFormat(
    76, "XKV1", "QffffffffI", "TimeUS,Alt,CRt,SDAlt,SDCRt,Innov,SDInnov,TR,Bias,Rej", "smnmnmm-m-", "F000000-0-"
)
SIM = MessageFormat(
    77, "SIM", "QccCfLLffff", "TimeUS,Roll,Pitch,Yaw,Alt,Lat,Lng,Q1,Q2,Q3,Q4", "sddhmDU????", "FBBB0GG????"
)
SIMV = MessageFormat(78, "SIMV", "Qff", "TimeUS,Alt,CRt", "smn", "F00")
# AP_InertialSensor's LogStructure.h: IMU (the first IMU's gyro rad/s and accelerometer m/s/s, body FRD) and VIBE.
IMU = MessageFormat(
    79,
    "IMU",
    "QBffffffIIfBBHH",
    "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
    "s#EEEooo--O--zz",
    "F-000000-----00",
)
VIBE = MessageFormat(80, "VIBE", "QBfffI", "TimeUS,IMU,VibeX,VibeY,VibeZ,Clip", "s#----", "F-----")
# AP_NavEKF3's LogStructure.h: XKF2, the estimator's accelerometer bias (AX..AZ, m/s/s) and the body field (MX..MZ).
XKF2 = MessageFormat(
    81,
    "XKF2",
    "QBccccchhhhhhfff",
    "TimeUS,C,AX,AY,AZ,VWN,VWE,MN,ME,MD,MX,MY,MZ,IDX,IDY,IS",
    "s#---nnGGGGGGoor",
    "F----BBCCCCCC000",
)
VEHICLE_FORMATS: tuple[MessageFormat, ...] = (
    PARM,
    MSG,
    MODE,
    EV,
    ERR,
    BARO,
    GPS,
    BAT,
    RFND,
    CTUN,
    PIDA,
    XKF1,
    XKV1,
    SIM,
    SIMV,
    IMU,
    VIBE,
    XKF2,
)
