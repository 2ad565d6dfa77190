"""The DataFlash writer (autopilot/wire/dataflash.py) held to pymavlink's DFReader: what is written is what it reads.

Every format character, every field of every message this vehicle logs, with seeded random values: written to a
file, read back with ``DFReader_binary``, compared field by field (floats at their stored precision, scaled
fields at their scale). Units from FMTU, UNIT and MULT as DFReader resolves them.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pymavlink.DFReader import DFReader_binary

from autopilot.wire import dataflash as df

pytestmark = pytest.mark.unit

_STRING_LEN = {"n": 4, "N": 16, "Z": 64}


def _random_value(c: str, rng: np.random.Generator) -> object:
    """A value DFReader can give back for field type ``c`` (what the field can hold)."""
    if c in _STRING_LEN:
        n = int(rng.integers(0, _STRING_LEN[c] + 1))
        return "".join(chr(int(x)) for x in rng.integers(33, 127, n))
    if c == "a":
        return [int(x) for x in rng.integers(-(2**15), 2**15, 32)]
    if c in ("f", "d"):
        return float(rng.normal(0.0, 1e3))
    if c == "M":
        return int(rng.integers(0, 128))  # DFReader reads M as a signed byte: modes are below 128
    lo, hi = df._INT_RANGE[c]
    if c in "cCeEL":
        scale = df.FORMAT_CHARS[c][1]
        return float(rng.integers(lo, hi + 1)) / scale
    return int(rng.integers(lo, hi, endpoint=True, dtype=np.int64 if c != "Q" else np.uint64))


def _expected(c: str, v: object) -> object:
    if c == "f":
        return struct.unpack("<f", struct.pack("<f", v))[0]
    if c in "cCeEL":
        scale = df.FORMAT_CHARS[c][1]
        return round(v * scale) / scale  # type: ignore[operator]
    return v


def _same(c: str, got: object, want: object) -> bool:
    if c in "cCeEL":
        return math.isclose(float(got), float(want), rel_tol=1e-12, abs_tol=1e-12)  # type: ignore[arg-type]
    if c == "a":
        return list(got) == list(want)  # type: ignore[call-overload]
    return got == want


def _write(tmp_path, formats, rows_by_format) -> DFReader_binary:
    path = tmp_path / "00000001.BIN"
    body = b"".join(df.records(fmt, rows) for fmt, rows in rows_by_format)
    path.write_bytes(df.log_header(formats) + body)
    return DFReader_binary(str(path))


def _round_trip(tmp_path, formats, n_rows: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    rows_by_format = []
    for fmt in formats:
        rows = []
        for k in range(n_rows):
            row = [_random_value(c, rng) for c in fmt.format]
            if fmt.format[0] == "Q":
                row[0] = 1000 * (k + 1)  # TimeUS: increasing, as a log's clock is
            rows.append(row)
        rows_by_format.append((fmt, rows))
    reader = _write(tmp_path, formats, rows_by_format)
    for fmt, rows in rows_by_format:
        got = []
        reader.rewind()
        while (m := reader.recv_match(type=fmt.name)) is not None:
            got.append(m)
        assert len(got) == len(rows), fmt.name
        for m, row in zip(got, rows, strict=True):
            for label, c, v in zip(fmt.labels, fmt.format, row, strict=True):
                assert _same(c, getattr(m, label), _expected(c, v)), (fmt.name, label, getattr(m, label), v)


def test_every_format_character_round_trips(tmp_path) -> None:
    chars = [c for c in df.FORMAT_CHARS]
    formats = []
    for k in range(0, len(chars), 6):
        part = "Q" + "".join(chars[k : k + 6])
        cols = ",".join(["TimeUS"] + [f"F{j}" for j in range(len(part) - 1)])
        formats.append(
            df.MessageFormat(10 + k, f"T{k}", part, cols, "s" + "-" * (len(part) - 1), "F" + "-" * (len(part) - 1))
        )
    _round_trip(tmp_path, formats, n_rows=40, seed=11)


def test_every_vehicle_message_round_trips(tmp_path) -> None:
    _round_trip(tmp_path, df.VEHICLE_FORMATS, n_rows=25, seed=12)


def test_units_and_multipliers_as_the_tools_read_them(tmp_path) -> None:
    reader = _write(tmp_path, df.VEHICLE_FORMATS, [(df.CTUN, [[5, *([0.0] * 12)]])])
    fmts = {f.name: f for f in reader.formats.values()}
    ctun, baro, bat = fmts["CTUN"], fmts["BARO"], fmts["BAT"]
    assert [ctun.get_unit(c) for c in ("TimeUS", "Alt", "DAlt", "CRt")] == ["µs", "m", "m", "cm/s"]
    assert [baro.get_unit(c) for c in ("Press", "Temp", "SMS")] == ["Pa", "degC", "ms"]
    assert bat.get_unit("Volt") == "V" and bat.get_unit("Instance") == "instance"
    assert ctun.len == df.CTUN.length and fmts["FMT"].len == 89  # LogStructure.h's sizeof(log_Format)
    imu, vibe = fmts["IMU"], fmts["VIBE"]
    assert [imu.get_unit(c) for c in ("GyrX", "AccZ", "T", "GHz")] == ["rad/s", "m/s/s", "degC", "Hz"]
    assert (imu.len, vibe.len) == (54, 28)  # sizeof(log_IMU), sizeof(log_Vibe) (AP_InertialSensor/LogStructure.h)
    assert vibe.columns == ["TimeUS", "IMU", "VibeX", "VibeY", "VibeZ", "Clip"]
    xkf2 = fmts["XKF2"]
    assert [xkf2.get_unit(c) for c in ("AZ", "VWN", "MZ", "IS")] == ["", "m/s", "mGauss", "rad"]
    assert xkf2.len == 46  # sizeof(log_XKF2) (AP_NavEKF3/LogStructure.h)


def test_a_record_is_always_written_even_from_bad_numbers(tmp_path) -> None:
    """Out-of-range and non-finite values are clamped or zeroed (a log row never raises in flight)."""
    row = [7, 1, math.nan, math.inf, 1e9, -1e9, 10**7, 0.0, 0.0, 3]
    reader = _write(tmp_path, df.VEHICLE_FORMATS, [(df.BARO, [row])])
    m = reader.recv_match(type="BARO")
    assert math.isnan(m.Alt) and math.isinf(m.Press)
    assert m.Temp == pytest.approx((2**15 - 1) / 100.0) and m.CRt == pytest.approx(-1e9)


@pytest.mark.parametrize(
    "args",
    [
        (300, "X", "Q", "TimeUS", "s", "F"),  # type id beyond a byte
        (20, "TOOLONG", "Q", "TimeUS", "s", "F"),
        (20, "X", "Qf", "TimeUS", "s-", "F-"),  # a label short
        (20, "X", "Qx", "TimeUS,V", "s-", "F-"),  # no such format character
        (20, "X", "Qf", "TimeUS,V", "sK", "F-"),  # no such unit
        (20, "X", "Z" * 4, "A,B,C,D", "----", "----"),  # 259 bytes: FMT's Length is a byte
    ],
)
def test_bad_formats_are_refused(args) -> None:
    with pytest.raises(ValueError):
        df.MessageFormat(*args)


def test_duplicate_ids_are_refused() -> None:
    with pytest.raises(ValueError):
        df.log_header([df.CTUN, df.MessageFormat(df.CTUN.type_id, "XXXX", "Q", "TimeUS", "s", "F")])
