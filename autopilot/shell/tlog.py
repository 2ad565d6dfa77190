"""Telemetry log in MAVProxy's .tlog format: per message an 8-byte big-endian µs timestamp + the raw frame.

pymavlink's ``mavutil.mavlink_connection(path)`` reads it back. The timestamp is the wall-clock epoch at
start plus *vehicle* time, so the log's clock runs with the simulation at any lockstep speed.
Writes are buffered and flushed at least once per second of wall time and on close.

Bounded disk (:class:`TlogCap`): the .tlogs of one vehicle (``vtol-<sysid>-*.tlog`` in the log directory) stay under
LOG_MAX_MB, the onboard logs' cap. At a flush, a file past a quarter of the cap is closed and the next one started
(each is whole: every record stands alone), and the oldest files are deleted until the rest fits; the file being
written is never deleted.
"""

from __future__ import annotations

import os
import re
import struct
import time
from collections.abc import Callable
from pathlib import Path

from autopilot.wire.framing import Frame

_TS = struct.Struct(">Q")
_NAME = re.compile(r"(\d{8}-\d{6})(?:-(\d+))?\.tlog")  # what new_log_path names after vtol-<sysid>-


class TlogCap:
    """Where a vehicle's .tlogs go (``log_dir``, ``sysid``) and how many bytes they may take (``max_bytes()``)."""

    SEGMENTS = 4  # a file is rotated at a quarter of the cap

    def __init__(self, log_dir: Path, sysid: int, max_bytes: Callable[[], float]) -> None:
        self.log_dir, self.sysid, self.max_bytes = Path(log_dir), sysid, max_bytes

    def files(self) -> list[Path]:
        """This vehicle's .tlogs, oldest first: by the start time and counter in the name (files started in one
        second have equal modification times on coarse-clock filesystems), then by modification time."""
        found = []
        for path in self.log_dir.glob(f"vtol-{self.sysid}-*.tlog"):
            try:
                mtime = path.stat().st_mtime_ns
            except OSError:
                continue
            named = _NAME.fullmatch(path.name[len(f"vtol-{self.sysid}-") :])
            key = (named.group(1), int(named.group(2) or 0)) if named else ("", 0)
            found.append((key, mtime, path.name, path))
        return [path for *_, path in sorted(found)]

    def enforce(self, current: Path) -> list[Path]:
        """Delete the oldest files but ``current`` until all fit under the cap; returns those deleted."""
        files = self.files()
        sizes = {p: _size(p) for p in files}
        total = sum(sizes.values())
        deleted = []
        for path in files:
            if total <= self.max_bytes():
                break
            if path == current:
                continue
            try:
                path.unlink()
            except OSError:
                continue
            deleted.append(path)
            total -= sizes[path]
        return deleted


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0


class TlogWriter:
    def __init__(self, path: Path, epoch_s: float | None = None, cap: TlogCap | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.cap = cap
        self.file_bytes = 0  # in the file being written
        self._f = open(self.path, "ab", buffering=1 << 16)
        self.epoch_us = int((time.time() if epoch_s is None else epoch_s) * 1e6)
        self.vehicle_time_s = 0.0
        self._last_flush = time.monotonic()
        self.bytes_written = 0

    def write(self, frame: Frame, vehicle_time_s: float | None = None) -> None:
        t = self.vehicle_time_s if vehicle_time_s is None else vehicle_time_s
        self.bytes_written += self._f.write(_TS.pack(self.epoch_us + int(t * 1e6)) + frame)

    def write_many(self, frames: list[bytes], vehicle_time_s: float) -> None:
        """Several frames with one timestamp, in one write (the sensor frame and our reply each tick)."""
        ts = _TS.pack(self.epoch_us + int(vehicle_time_s * 1e6))
        self.bytes_written += self._f.write(ts + ts.join(frames))

    def rotate_and_trim(self) -> None:
        """Under the cap: a new file once this one passes its share, then the oldest files deleted."""
        cap = self.cap
        if cap is None:
            return
        in_file = self.bytes_written - self.file_bytes
        if in_file > cap.max_bytes() / cap.SEGMENTS:
            self._f.close()
            self.path = new_log_path(cap.log_dir, cap.sysid, after=self.path)
            self._f = open(self.path, "ab", buffering=1 << 16)
            self.file_bytes = self.bytes_written
        cap.enforce(self.path)

    def maybe_flush(self, now_wall_s: float) -> None:
        if now_wall_s - self._last_flush >= 1.0:
            self.flush()
            self._last_flush = now_wall_s

    def flush(self) -> None:
        """To disk (the once-a-second task), then kept under the cap."""
        if not self._f.closed:
            self._f.flush()
            self.rotate_and_trim()

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            try:
                os.fsync(self._f.fileno())
            except OSError:
                pass
            self._f.close()


def new_log_path(log_dir: Path, sysid: int, after: Path | None = None) -> Path:
    """``<log_dir>/vtol-<sysid>-<YYYYmmdd-HHMMSS>[-n].tlog``: one file per run, never overwritten. A file that
    follows ``after`` (a rotation) is named after it, never with the name of one already deleted."""
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    n = 0
    named = _NAME.fullmatch(after.name[len(f"vtol-{sysid}-") :]) if after is not None else None
    if named is not None and named.group(1) >= stamp:
        stamp, n = named.group(1), int(named.group(2) or 0) + 1
    path = log_dir / (f"vtol-{sysid}-{stamp}-{n}.tlog" if n else f"vtol-{sysid}-{stamp}.tlog")
    while path.exists():
        n += 1
        path = log_dir / f"vtol-{sysid}-{stamp}-{n}.tlog"
    return path
