"""The onboard logs' folder as MAVLink FTP serves it, read-only: ``/APM/LOGS``, the log directory of ArduPilot's
boards (HAL_BOARD_LOG_DIRECTORY), which MAVProxy's ``ftp list /APM/LOGS`` and ``ftp get`` read.

Only names the folder itself holds are served: ``NNNNNNNN.BIN`` (eight digits, as :class:`~.onboard_log.LogFolder`
writes them) and ``LASTLOG.TXT``. A path is matched against those names, never joined onto the folder, so ``..``,
other directories and absolute paths name nothing; a file is opened without following a symbolic link
(``O_NOFOLLOW``) and must be a regular file, so a link planted in the folder serves nothing either. A log is mapped,
not read, when it is opened: a session costs no copy of a large file, and the control loop never waits for one.
"""

from __future__ import annotations

import mmap
import os
import re
import stat

from .onboard_log import LogFolder

LOG_DIR = "APM/LOGS"
_LOG_NAME = re.compile(r"[0-9]{8}\.BIN|LASTLOG\.TXT")


class FtpLogs:
    def __init__(self, folder: LogFolder) -> None:
        self.folder = folder

    def listing(self, path: str) -> list[bytes] | None:
        """Entries of ``APM`` or ``APM/LOGS`` (no leading or trailing slash), None for any other path."""
        if path == "APM":
            return [b"DLOGS"]
        if path != LOG_DIR:
            return None
        entries = [f"F{self.folder.file(n).name}\t{self.folder.size(n)}".encode("ascii") for n in self.folder.numbers()]
        last = self.read(f"{LOG_DIR}/LASTLOG.TXT")
        if last is not None:
            entries.append(f"FLASTLOG.TXT\t{len(last)}".encode("ascii"))
        return entries

    def read(self, path: str) -> bytes | mmap.mmap | None:
        """The file ``APM/LOGS/<name>`` (mapped), or None: no such name, a link, not a regular file."""
        folder, _, name = path.rpartition("/")
        if folder != LOG_DIR or not _LOG_NAME.fullmatch(name):
            return None
        try:
            fd = os.open(self.folder.path / name, os.O_RDONLY | os.O_NOFOLLOW)
        except OSError:
            return None
        try:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode):
                return None
            return mmap.mmap(fd, info.st_size, access=mmap.ACCESS_READ) if info.st_size else b""
        except (OSError, ValueError):
            return None
        finally:
            os.close(fd)
