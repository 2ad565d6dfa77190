"""Telemetry log in MAVProxy's .tlog format: per message an 8-byte big-endian µs timestamp + the raw frame.

pymavlink's ``mavutil.mavlink_connection(path)`` reads it back. The timestamp is the wall-clock epoch at
start plus *vehicle* time, so the log's clock runs with the simulation at any lockstep speed.
Writes are buffered and flushed at least once per second of wall time and on close.
"""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path

_TS = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: Path, epoch_s: float | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "ab", buffering=1 << 16)
        self.epoch_us = int((time.time() if epoch_s is None else epoch_s) * 1e6)
        self.vehicle_time_s = 0.0
        self._last_flush = time.monotonic()
        self.bytes_written = 0

    def write(self, frame: bytes, vehicle_time_s: float | None = None) -> None:
        t = self.vehicle_time_s if vehicle_time_s is None else vehicle_time_s
        self.bytes_written += self._f.write(_TS.pack(self.epoch_us + int(t * 1e6)) + frame)

    def write_many(self, frames: list[bytes], vehicle_time_s: float) -> None:
        """Several frames with one timestamp, in one write (the sensor frame and our reply each tick)."""
        ts = _TS.pack(self.epoch_us + int(vehicle_time_s * 1e6))
        self.bytes_written += self._f.write(ts + ts.join(frames))

    def maybe_flush(self, now_wall_s: float) -> None:
        if now_wall_s - self._last_flush >= 1.0:
            self.flush()
            self._last_flush = now_wall_s

    def flush(self) -> None:
        if not self._f.closed:
            self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            try:
                os.fsync(self._f.fileno())
            except OSError:
                pass
            self._f.close()


def new_log_path(log_dir: Path, sysid: int) -> Path:
    """``<log_dir>/vtol-<sysid>-<YYYYmmdd-HHMMSS>[-n].tlog``: one file per run, never overwritten."""
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = log_dir / f"vtol-{sysid}-{stamp}.tlog"
    n = 1
    while path.exists():
        path = log_dir / f"vtol-{sysid}-{stamp}-{n}.tlog"
        n += 1
    return path
