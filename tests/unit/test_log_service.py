"""The log protocol (autopilot/shell/log_service.py) through the shell's wiring (tests/unit/shell_rig.py): listing,
QGroundControl's download sequence with LOG_DATA lost, the ends of files, erase, and thousands of hostile requests."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from autopilot.shell.log_service import DATA_BYTES, DATA_PER_RUN
from autopilot.shell.onboard_log import LogFolder
from autopilot.shell.services import Storage

from .shell_rig import COMPID, SYSID, Rig, of_type, texts

pytestmark = pytest.mark.unit

QGC_BIN_CHUNKS = 512  # QGroundControl's LogDownloadController: a request covers 512 LOG_DATA
SIZES = (0, 1, 89, 90, 91, 3 * 512 * 90 + 17)  # log 1 .. 6


def _rig(tmp_path, sizes=SIZES, seed: int = 1) -> tuple[Rig, LogFolder, dict[int, bytes]]:
    folder = LogFolder(tmp_path / "bin-1")
    rng = np.random.default_rng(seed)
    files = {}
    for n, size in enumerate(sizes, start=1):
        data = rng.integers(0, 256, size, dtype=np.uint8).tobytes()
        folder.file(n).write_bytes(data)
        files[n] = data
    return Rig(storage=Storage(logs=folder)), folder, files


def _poll(rig: Rig, runs: int = 100_000) -> list:
    """The log task run until it has nothing left to send; what link ``a`` got."""
    got = []
    for _ in range(runs):
        rig.services.logs.poll()
        msgs = rig.a.take()
        got += msgs
        if not msgs:
            break
    return got


def _request_list(rig: Rig, start: int = 0, end: int = 0xFFFF) -> list:
    got = rig.send(rig.gcs_mav.log_request_list_encode(SYSID, COMPID, start, end))
    return of_type(got + _poll(rig), "LOG_ENTRY")


def _request_data(rig: Rig, log_id: int, ofs: int, count: int, drop=None) -> list:
    rig.send(rig.gcs_mav.log_request_data_encode(SYSID, COMPID, log_id, ofs, count))
    data = of_type(_poll(rig), "LOG_DATA")
    return [m for m in data if drop is None or drop.random() >= 0.1]


def qgc_download(rig: Rig, log_id: int, size: int, seed: int) -> bytes:
    """QGroundControl's sequence: a bin of 512 chunks at a time; after each answer, the first chunk missing and the
    rest of its bin asked for again (its hole re-request), until every chunk came; 10 % of LOG_DATA dropped."""
    drop = np.random.default_rng(seed)
    chunks = -(-size // DATA_BYTES)
    received: dict[int, bytes] = {}
    for _ in range(10_000):
        missing = [k for k in range(chunks) if k not in received]
        if not missing:
            break
        first = missing[0]
        end = min((first // QGC_BIN_CHUNKS + 1) * QGC_BIN_CHUNKS, chunks)
        for m in _request_data(rig, log_id, first * DATA_BYTES, (end - first) * DATA_BYTES, drop):
            assert m.id == log_id and m.ofs % DATA_BYTES == 0 and 0 < m.count <= DATA_BYTES
            received[m.ofs // DATA_BYTES] = bytes(m.data[: m.count])
    return b"".join(received[k] for k in range(chunks))


def test_the_list_is_one_based_oldest_first(tmp_path) -> None:
    rig, folder, files = _rig(tmp_path)
    folder.remove(1)  # numbers 2..6 on disk: list entries 1..5
    entries = _request_list(rig)
    assert [e.id for e in entries] == [1, 2, 3, 4, 5]
    assert {e.num_logs for e in entries} == {5} and {e.last_log_num for e in entries} == {5}
    assert [e.size for e in entries] == [len(files[n]) for n in (2, 3, 4, 5, 6)]
    assert all(e.time_utc > 1_600_000_000 for e in entries)
    part = _request_list(rig, 2, 3)
    assert [(e.id, e.last_log_num) for e in part] == [(2, 3), (3, 3)]


def test_an_empty_list_is_one_entry_with_id_0(tmp_path) -> None:
    rig, _, _ = _rig(tmp_path, sizes=())
    entries = _request_list(rig)
    assert [(e.id, e.num_logs, e.last_log_num, e.size) for e in entries] == [(0, 0, 0, 0)]


@pytest.mark.parametrize("log_id", range(1, len(SIZES) + 1))
def test_qgc_download_with_lost_log_data_equals_the_file(tmp_path, log_id: int) -> None:
    rig, _, files = _rig(tmp_path)
    assert qgc_download(rig, log_id, len(files[log_id]), seed=log_id) == files[log_id]


def test_the_end_of_a_file_is_a_log_data_of_count_0(tmp_path) -> None:
    rig, _, files = _rig(tmp_path)
    size = len(files[5])  # 91 bytes
    tail = _request_data(rig, 5, 90, 512 * 90)
    assert [(m.ofs, m.count) for m in tail] == [(90, 1)]
    past = _request_data(rig, 5, 10 * size, 90)
    assert [(m.ofs, m.count) for m in past] == [(10 * size, 0)]
    whole = _request_data(rig, 4, 0, 0xFFFFFFFF)  # exactly 90 bytes: one full LOG_DATA, then nothing
    assert [(m.ofs, m.count) for m in whole] == [(0, 90)]


def test_an_unknown_id_is_not_answered_and_ends_the_transfer(tmp_path) -> None:
    rig, _, _ = _rig(tmp_path)
    rig.send(rig.gcs_mav.log_request_data_encode(SYSID, COMPID, 6, 0, 512 * 90))
    assert rig.services.logs.downloading
    for bad in (0, 7, 65535):
        assert _request_data(rig, bad, 0, 90) == []
    assert not rig.services.logs.downloading


def test_streaming_is_paced_and_request_end_stops_it(tmp_path) -> None:
    rig, _, _ = _rig(tmp_path)
    rig.send(rig.gcs_mav.log_request_data_encode(SYSID, COMPID, 6, 0, 512 * 90))
    rig.services.logs.poll()
    assert len(of_type(rig.a.take(), "LOG_DATA")) == DATA_PER_RUN
    rig.send(rig.gcs_mav.log_request_end_encode(SYSID, COMPID))
    assert not rig.services.logs.downloading and _poll(rig) == []


def test_erase_when_disarmed_deletes_every_log_and_ends_a_download(tmp_path) -> None:
    rig, folder, _ = _rig(tmp_path)
    rig.send(rig.gcs_mav.log_request_data_encode(SYSID, COMPID, 6, 0, 512 * 90))
    rig.send(rig.gcs_mav.log_erase_encode(SYSID, COMPID))
    assert folder.numbers() == [] and not rig.services.logs.downloading
    assert _request_list(rig)[0].num_logs == 0


def test_erase_while_armed_is_refused(tmp_path) -> None:
    rig, folder, files = _rig(tmp_path)
    rig.armed()
    got = rig.send(rig.gcs_mav.log_erase_encode(SYSID, COMPID))
    assert "Log erase refused while armed" in texts(got)
    assert folder.numbers() == list(files)


def _hostile(rig: Rig, rng: np.random.Generator) -> None:
    kind = int(rng.integers(0, 5))
    big = int(rng.choice([0, 1, 89, 90, 91, 2**16 - 1, 2**31, 2**32 - 1]))
    num = int(rng.integers(0, 2**32)) if rng.random() < 0.5 else big
    log_id = int(rng.choice([0, 1, 2, 5, 6, 7, 100, 65535]))
    mav = rig.gcs_mav
    if kind == 0:
        msg = mav.log_request_list_encode(SYSID, COMPID, int(rng.integers(0, 2**16)), int(rng.integers(0, 2**16)))
    elif kind in (1, 2):
        msg = mav.log_request_data_encode(SYSID, COMPID, log_id, num, big)
    elif kind == 3:
        msg = mav.log_request_end_encode(SYSID, COMPID)
    else:
        msg = mav.log_erase_encode(SYSID, COMPID)  # armed: refused
    rig.send(msg)


def test_ten_thousand_hostile_requests_lose_no_log(tmp_path) -> None:
    rig, folder, files = _rig(tmp_path)
    rig.armed()  # the vehicle flies on; an erase now must be refused
    digests = {n: hashlib.sha256(d).hexdigest() for n, d in files.items()}
    rng = np.random.default_rng(2026)
    sent = 0
    for _ in range(10_000):
        _hostile(rig, rng)
        for _ in range(int(rng.integers(0, 3))):
            rig.services.logs.poll()
        for m in rig.a.take():
            if m.get_type() == "LOG_DATA":
                data = files[m.id]
                assert 0 <= m.count <= DATA_BYTES and m.ofs + m.count <= max(len(data), m.ofs)
                assert bytes(m.data[: m.count]) == data[m.ofs : m.ofs + m.count]
                sent += 1
            elif m.get_type() == "LOG_ENTRY":
                assert 1 <= m.id <= m.last_log_num <= m.num_logs == len(files)
                assert m.size == len(files[m.id])
    assert sent > 1000  # the requests were served, not only survived
    assert {n: hashlib.sha256(folder.file(n).read_bytes()).hexdigest() for n in folder.numbers()} == digests
    assert rig.core.armed
