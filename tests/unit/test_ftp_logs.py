"""The onboard logs over MAVLink FTP (autopilot/shell/ftp_logs.py): ``/APM/LOGS`` listed and read as MAVProxy's
``ftp`` does, and 10 000 hostile requests (``..``, other folders, a planted symbolic link, random offsets and
sessions) answered with FTP's errors, never a byte from outside the folder, no log changed."""

from __future__ import annotations

import hashlib
import zlib

import numpy as np
import pytest

from autopilot.shell.onboard_log import LogFolder
from autopilot.shell.services import Storage

from .ftp_fuzz import BURST, CRC32, LIST, OPEN_RO, READ, RESET, TERMINATE, payload
from .shell_rig import Rig
from .test_ftp import FILE_NOT_FOUND, burst_download, check_answer, ftp, nak_code, one

pytestmark = pytest.mark.unit

SECRET = b"outside the log folder: never served " * 20


def _rig(tmp_path) -> tuple[Rig, LogFolder, dict[str, bytes]]:
    folder = LogFolder(tmp_path / "logs" / "bin-1")
    rng = np.random.default_rng(4)
    files = {}
    for n, size in ((1, 1000), (2, 5 * 239 * 16 + 7)):
        files[f"{n:08d}.BIN"] = rng.integers(0, 256, size, dtype=np.uint8).tobytes()
        folder.file(n).write_bytes(files[f"{n:08d}.BIN"])
    (folder.path / "LASTLOG.TXT").write_text("2\n")
    files["LASTLOG.TXT"] = b"2\n"
    secret = tmp_path / "secret.txt"
    secret.write_bytes(SECRET)
    (folder.path / "00000009.BIN").symlink_to(secret)  # planted: must serve nothing
    (folder.path / "LASTLOG.TXT.bak").symlink_to(secret)
    return Rig(storage=Storage(logs=folder)), folder, files


def _entries(reply: dict) -> list[bytes]:
    return [e for e in reply["data"].split(b"\0") if e]


def test_the_log_folder_is_listed_as_on_an_ardupilot_board(tmp_path) -> None:
    rig, _, files = _rig(tmp_path)
    assert _entries(one(rig, payload(1, 0, LIST, b"/"))) == [b"D@PARAM", b"DAPM"]
    assert _entries(one(rig, payload(3, 0, LIST, b"/APM"))) == [b"DLOGS"]
    listed = _entries(one(rig, payload(5, 0, LIST, b"/APM/LOGS/")))
    assert listed == [f"F{name}\t{len(data)}".encode() for name, data in files.items()]


@pytest.mark.parametrize("name", ["00000001.BIN", "00000002.BIN", "LASTLOG.TXT"])
def test_a_log_read_in_bursts_equals_the_file(tmp_path, name: str) -> None:
    rig, _, files = _rig(tmp_path)
    assert burst_download(rig, session=1, path=f"/APM/LOGS/{name}".encode()) == files[name]
    crc = one(rig, payload(900, 0, CRC32, f"APM/LOGS/{name}".encode()))
    assert int.from_bytes(crc["data"], "little") == zlib.crc32(files[name], 0xFFFFFFFF) ^ 0xFFFFFFFF


HOSTILE = [
    b"/APM/LOGS/../../secret.txt",
    b"/APM/LOGS/../LOGS/00000001.BIN",
    b"APM/LOGS/./00000001.BIN",
    b"/APM/LOGS//00000001.BIN",
    b"/APM/LOGS/00000001.BIN/..",
    b"/APM/LOGS/00000009.BIN",  # the symbolic link
    b"/APM/LOGS/LASTLOG.TXT.bak",
    b"/APM/LOGS/1.BIN",
    b"/APM/LOGS/00000001.bin",
    b"/APM/LOGS/00000001.BIN?withdefaults=1",
    b"//APM/LOGS/00000001.BIN",
    b"/APM/LOGS/\xff\xfe.BIN",
    b"/etc/passwd",
    b"../../../../etc/passwd",
    b"/APM/LOGS/..",
    b"/APM/..",
]


@pytest.mark.parametrize("path", HOSTILE)
def test_hostile_paths_are_file_not_found(tmp_path, path: bytes) -> None:
    rig, _, _ = _rig(tmp_path)
    assert nak_code(one(rig, payload(1, 0, OPEN_RO, path))) == FILE_NOT_FOUND
    assert nak_code(one(rig, payload(3, 1, LIST, path))) == FILE_NOT_FOUND
    assert nak_code(one(rig, payload(5, 1, CRC32, path))) == FILE_NOT_FOUND
    assert rig.ftp.open_sessions == 0


def test_ten_thousand_hostile_ftp_requests_serve_nothing_outside_and_lose_no_log(tmp_path) -> None:
    rig, folder, files = _rig(tmp_path)
    digests = {name: hashlib.sha256(d).hexdigest() for name, d in files.items()}
    paths = HOSTILE + [b"/APM/LOGS/00000001.BIN", b"/APM/LOGS/00000002.BIN", b"/APM/LOGS", b"/APM/LOGS/LASTLOG.TXT"]
    opcodes = [OPEN_RO, OPEN_RO, READ, BURST, BURST, LIST, CRC32, TERMINATE, RESET]
    rng = np.random.default_rng(21)
    served = 0
    for k in range(10_000):
        rig.wall_s += 0.01
        opcode = int(rng.choice(opcodes))
        path = paths[int(rng.integers(0, len(paths)))]
        offset = int(rng.choice([0, 239, 1000, int(rng.integers(0, 20_000)), 2**32 - 1]))
        size = len(path) if opcode in (OPEN_RO, LIST, CRC32) else int(rng.choice([0, 1, 100, 239, 255]))
        body = payload(k, int(rng.integers(0, 4)), opcode, path[:239] if opcode in (OPEN_RO, LIST, CRC32) else b"",
                       offset, size)  # fmt: skip
        replies = ftp(rig, body)
        check_answer(body, replies)
        for r in replies:
            if r["opcode"] == 128 and r["req_opcode"] in (READ, BURST):
                # Every byte served is a log's, at its offset (the link's target, SECRET, has other bytes).
                assert any(r["data"] == d[r["offset"] : r["offset"] + len(r["data"])] for d in files.values())
                served += 1
    assert served > 500
    now = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.path.iterdir() if not p.is_symlink()}
    assert now == digests
