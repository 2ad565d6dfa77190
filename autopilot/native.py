"""Which of the flight core's compiled modules a process runs: the compiled ones, or their sources when told to.

``setup.py`` compiles the modules of :data:`COMPILED` with mypyc (the compiler mypy ships: the same annotated Python,
as C) when the machine has a C compiler, and records each source's SHA-256 beside them in :data:`STAMP`. Python
imports a compiled module (``imu_filter.cpython-311-x86_64-linux-gnu.so``) before its source, so a source edited
after the build would be shadowed by the old code; :func:`use_sources_if_stale`, run by ``autopilot.core`` before
anything imports them, puts a :class:`SourceFinder` ahead of the others, so every one of them is imported from its
source, when any source differs from its recorded hash, or when ``VTOL_PURE_PYTHON`` is set (non-empty). All or
none: compiled code checks the types of the compiled classes it is handed. ``make`` rebuilds them when a source
changes.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.machinery
import importlib.util
import json
import os
import sys
from pathlib import Path

# The flight core's modules (autopilot/core) that run compiled: every one but these, each with its reason.
INTERPRETED = {
    "__init__": "the package: it chooses compiled or source before any of them is imported",
    "hotpath": "new_record is tuple.__new__ itself, which mypyc cannot take as a function",
    "mission": "a mission's opaque id is the CRC of its items' repr, and a compiled item would hold a whole number "
    "given for a float field as a float: 3 would become 3.0, and the id would change",
}
COMPILED = tuple(sorted(p.stem for p in (Path(__file__).parent / "core").glob("*.py") if p.stem not in INTERPRETED))
STAMP = "compiled.json"  # in autopilot/core: {module: sha256 of its source when compiled}
PURE_ENV = "VTOL_PURE_PYTHON"


def source_hash_of(source: bytes) -> str:
    return hashlib.sha256(source).hexdigest()


def source_hash(path: Path) -> str:
    return source_hash_of(path.read_bytes())


def compiled_files(folder: Path, name: str) -> list[Path]:
    """The extension modules built from ``folder/name.py`` (one per ABI suffix)."""
    return [folder / f"{name}{suffix}" for suffix in importlib.machinery.EXTENSION_SUFFIXES
            if (folder / f"{name}{suffix}").exists()]  # fmt: skip


def stale(folder: Path, names: tuple[str, ...] = COMPILED) -> list[str]:
    """The modules of ``names`` compiled in ``folder`` whose source differs from the hash recorded when they were
    compiled (a missing or unreadable record: all compiled ones)."""
    return _stale(folder, _built(folder, names))


def _built(folder: Path, names: tuple[str, ...]) -> list[str]:
    return [n for n in names if compiled_files(folder, n)]


def _stale(folder: Path, built: list[str]) -> list[str]:
    if not built:
        return []
    try:
        recorded = json.loads((folder / STAMP).read_text())
    except (OSError, ValueError):
        return built
    return [n for n in built if recorded.get(n) != source_hash(folder / f"{n}.py")]


class SourceFinder(importlib.abc.MetaPathFinder):
    """Finds ``package.name`` for each of ``names`` at its source, ahead of the compiled module beside it: whatever
    imports one first, and in whatever order, every one of them runs as Python."""

    def __init__(self, package: str, folder: Path, names: tuple[str, ...]) -> None:
        self.sources = {f"{package}.{n}": folder / f"{n}.py" for n in names}

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        source = self.sources.get(fullname)
        return None if source is None else importlib.util.spec_from_file_location(fullname, source)


def use_sources_if_stale(package: str, folder: Path, names: tuple[str, ...] = COMPILED) -> list[str]:
    """From now on, import ``names`` from their sources (a :class:`SourceFinder` first on ``sys.meta_path``, before
    anything imports them) when one is stale or ``VTOL_PURE_PYTHON`` is set; say so once on stderr when stale.
    Returns the modules that run compiled."""
    built = _built(folder, names)
    old = _stale(folder, built)
    if not built or (not old and not os.environ.get(PURE_ENV)):
        return built  # nothing compiled, or a fresh build not refused
    if old:
        print(f"vtol-sitl: {', '.join(n + '.py' for n in old)} changed since compiled; running the flight core's "
              f"compiled modules as Python (make rebuilds them)", file=sys.stderr)  # fmt: skip
    sys.meta_path.insert(0, SourceFinder(package, folder, names))
    return []
