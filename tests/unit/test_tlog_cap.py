"""The .tlog under LOG_MAX_MB (autopilot/shell/tlog.py): rotated at a quarter of the cap, oldest files deleted, the
file being written never; every file left is whole (pymavlink reads every frame of it)."""

from __future__ import annotations

import os

import pytest
from pymavlink import mavutil

from autopilot.shell.tlog import TlogCap, TlogWriter, new_log_path
from autopilot.wire.dialect import codec

pytestmark = pytest.mark.unit

CAP_BYTES = 200_000


def _frames(n: int) -> list[bytes]:
    mav = codec(1, 1)
    return [mav.statustext_encode(6, f"frame {k:06d}".encode()).pack(mav) for k in range(n)]


def _read(path) -> list[str]:
    conn = mavutil.mavlink_connection(str(path))
    texts = []
    while (m := conn.recv_match(blocking=False)) is not None:
        assert m.get_type() != "BAD_DATA"
        texts.append(m.text)
    conn.close()
    return texts


def test_tlogs_stay_under_the_cap_and_the_newest_are_whole(tmp_path) -> None:
    other = tmp_path / "vtol-2-20260101-000000.tlog"  # another vehicle's: not ours to delete
    other.write_bytes(b"x" * 1000)
    cap = TlogCap(tmp_path, 1, lambda: CAP_BYTES)
    writer = TlogWriter(new_log_path(tmp_path, 1), epoch_s=0.0, cap=cap)
    first = writer.path
    frames = _frames(40_000)  # about 1.3 MB: more than six times the cap
    for k, frame in enumerate(frames):
        writer.write(frame, k * 0.01)
        if k % 500 == 499:  # the once-a-second flush
            writer.flush()
            assert sum(p.stat().st_size for p in cap.files()) <= CAP_BYTES
    writer.close()
    files = cap.files()
    assert len(files) >= 3 and first not in files and other.exists()
    assert files[-1] == writer.path
    texts = [t for path in files for t in _read(path)]
    # Oldest deleted first: what is left is the end of the run, in order, with no frame missing.
    assert texts == [f"frame {k:06d}" for k in range(40_000 - len(texts), 40_000)]


def test_the_file_being_written_is_never_deleted(tmp_path) -> None:
    cap = TlogCap(tmp_path, 1, lambda: 10.0)  # smaller than one frame
    old = tmp_path / "vtol-1-20000101-000000.tlog"
    old.write_bytes(b"y" * 100)
    os.utime(old, (1, 1))
    writer = TlogWriter(new_log_path(tmp_path, 1), epoch_s=0.0, cap=cap)
    for frame in _frames(50):
        writer.write(frame, 0.0)
    writer.flush()
    assert not old.exists() and writer.path.exists()
    for frame in _frames(3):  # written after the rotation: kept, whole
        writer.write(frame, 0.0)
    writer.close()
    assert _read(writer.path) == ["frame 000000", "frame 000001", "frame 000002"]


def test_without_a_cap_nothing_rotates(tmp_path) -> None:
    writer = TlogWriter(new_log_path(tmp_path, 1), epoch_s=0.0)
    for frame in _frames(5000):
        writer.write(frame, 0.0)
    writer.flush()
    writer.close()
    assert len(list(tmp_path.glob("*.tlog"))) == 1


def test_rotated_files_are_ordered_by_name_when_their_times_tie(tmp_path) -> None:
    """Files rotated within one second have one modification time on a coarse-clock filesystem (CI's did); the
    oldest is still found, and a rotation never takes back the name of a file already deleted."""
    cap = TlogCap(tmp_path, 1, lambda: 1e9)
    paths = [new_log_path(tmp_path, 1)]
    paths[0].write_bytes(b"z")
    for _ in range(11):
        paths.append(new_log_path(tmp_path, 1, after=paths[-1]))
        paths[-1].write_bytes(b"z")
    for path in paths:
        os.utime(path, ns=(1_000_000_000, 1_000_000_000))
    assert cap.files() == paths  # by start time, then counter
    paths[0].unlink()
    again = new_log_path(tmp_path, 1, after=paths[-1])
    assert again not in paths
