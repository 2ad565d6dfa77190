"""Where the flight core's design keeps SciPy's results between processes (:class:`autopilot.core.design.ResultStore`).

One file per result in ``$VTOL_CACHE_DIR`` (default ``$XDG_CACHE_HOME/vtol-sitl/design``, else
``~/.cache/vtol-sitl/design``; ``VTOL_CACHE_DIR=off`` keeps nothing). A result is named by a hash of the question
and of the SciPy, NumPy and processor that answered it (a new SciPy answers again), and carries a hash of the
question and the answer together: a file that does not match, or that cannot be read, is not an answer, and the
design asks SciPy. Files are written whole (a temporary file renamed), so vehicles started at once share the folder
safely. Each is about 100 bytes; past ``MAX_FILES`` the oldest quarter is removed. Nothing here runs on a tick.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import platform
import tempfile
from pathlib import Path

import numpy as np

CACHE_ENV = "VTOL_CACHE_DIR"
_CHECK = 32  # bytes: the sha256 at the end of each file
MAX_FILES = 4096  # past this many results (about 0.5 MB), a write removes the oldest quarter


def default_folder() -> Path | None:
    """The folder from the environment (None when ``VTOL_CACHE_DIR`` is ``off`` or empty)."""
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "no") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vtol-sitl" / "design"


def _cpu() -> bytes:
    """The processor's model and instruction-set flags (Linux; elsewhere the architecture alone): BLAS picks its
    kernels by them, and two kernels may round differently."""
    try:
        with open("/proc/cpuinfo", "rb") as f:
            first = f.read(1 << 16).split(b"\n\n", 1)[0]
    except OSError:
        return b""
    return b"|".join(ln for ln in first.splitlines() if ln.startswith((b"model name", b"flags")))


def solver_id() -> bytes | None:
    """What the results depend on beyond the question: SciPy's version file (read, not imported: importing it is what
    the store saves), NumPy's version, the machine's architecture and processor. None when SciPy cannot be found."""
    spec = importlib.util.find_spec("scipy")
    if spec is None or not spec.submodule_search_locations:
        return None
    try:
        version = (Path(next(iter(spec.submodule_search_locations))) / "version.py").read_bytes()
    except OSError:
        return None
    machine = f"|numpy {np.__version__}|{platform.machine()}|".encode() + _cpu()
    return hashlib.sha256(version).digest() + hashlib.sha256(machine).digest()


class DesignStore:
    def __init__(self, folder: Path, solver: bytes) -> None:
        self.folder, self.solver = Path(folder), solver

    @classmethod
    def default(cls) -> DesignStore | None:
        folder, solver = default_folder(), solver_id()
        return None if folder is None or solver is None else cls(folder, solver)

    def _path(self, key: bytes) -> Path:
        return self.folder / hashlib.sha256(self.solver + key).hexdigest()[:40]

    def _check(self, key: bytes, value: bytes) -> bytes:
        return hashlib.sha256(self.solver + key + b"=" + value).digest()

    def get(self, key: bytes) -> bytes | None:
        try:
            data = self._path(key).read_bytes()
        except OSError:
            return None
        value, check = data[:-_CHECK], data[-_CHECK:]
        return value if len(data) > _CHECK and check == self._check(key, value) else None

    def put(self, key: bytes, value: bytes) -> None:
        path = self._path(key)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".new-")
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(value + self._check(key, value))
                os.replace(tmp, path)
            except OSError:
                os.unlink(tmp)
                raise
            self._prune()
        except OSError:
            pass  # a read-only or full disk: the result is kept in this process only

    def _prune(self) -> None:
        """Past ``MAX_FILES`` results, the oldest quarter goes (by modification time): each noise setting and time
        step designed is a result, and a user tuning for months would otherwise fill the folder."""
        entries = [e for e in os.scandir(self.folder) if e.is_file() and not e.name.startswith(".")]
        if len(entries) <= MAX_FILES:
            return
        entries.sort(key=lambda e: e.stat().st_mtime_ns)
        for e in entries[: len(entries) - MAX_FILES * 3 // 4]:
            try:
                os.unlink(e.path)
            except OSError:
                pass  # another vehicle removed it first
