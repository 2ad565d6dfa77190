"""Which of vtol-sitl's compiled modules a process runs: the compiled ones, or their sources when told to.

``setup.py`` compiles the modules of :data:`COMPILED` with mypyc (the compiler mypy ships: the same annotated Python,
as C) when the machine has a C compiler, and records each source's SHA-256 beside them, in each package's
:data:`STAMP`. They are the flight core (all of ``autopilot.core`` but :data:`INTERPRETED`) and the per-tick path
around it (:data:`PER_TICK`: the sim link at both ends, the tick, telemetry, the logs, the plant and its sensors).
Python imports a compiled module (``tick.cpython-311-x86_64-linux-gnu.so``) before its source, so a source edited
after the build would be shadowed by the old code; :func:`use_sources_if_any_stale`, run by ``autopilot`` and
``sim_bridge`` before anything imports them, puts a :class:`SourceFinder` ahead of the others, so every one of them
is imported from its source, when any source differs from its recorded hash, or when ``VTOL_PURE_PYTHON`` is set
(non-empty). All or none: compiled code checks the types of the compiled classes it is handed, across packages (the
compiled tick is handed the compiled flight core). ``make`` rebuilds them when a source changes.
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
CORE = tuple(sorted(p.stem for p in (Path(__file__).parent / "core").glob("*.py") if p.stem not in INTERPRETED))

# Beyond the core, the modules each lockstep tick runs through (vtol-bench's per-tick budget, docs/performance.md),
# by package. The rest of those packages stays Python: it runs at a command, a connection or a wall-clock rate.
# Left Python on the path, each for its reason:
# - shell.raw_message: a tuple subclass, which mypyc cannot build;
# - shell.mission_service: a mission item's x and y are floats for MISSION_ITEM, integers for MISSION_ITEM_INT;
# - shell.links and shell.param_service: the unit tests hand the shell duck-typed links and replace a store's save;
# - plant.gps, plant.rangefinder: the in-process sim (sim_bridge.batch.sim_loop) injects a failure by replacing a
#   sensor's read, which a compiled instance refuses (plant.baro takes it through its ``through`` hook instead).
PER_TICK = {
    "autopilot.wire": ("dataflash", "framing", "shm", "simlink", "spin", "units"),
    "autopilot.shell": (
        "clock_hold", "downlink", "loops", "onboard_log", "outbox", "scheduler", "simclock", "simlink", "streams",
        "telemetry", "telemetry_fusion", "telemetry_imu", "telemetry_power", "texts", "tick", "tlog", "vehicle",
    ),
    "sim_bridge.plant": ("baro", "battery", "dynamics", "faults", "imu", "streams", "wind"),
    "sim_bridge.sim": ("link", "process"),
}  # fmt: skip
COMPILED: dict[str, tuple[str, ...]] = {"autopilot.core": CORE, **PER_TICK}  # package: its compiled modules
ROOT = Path(__file__).parent.parent  # the folder holding the autopilot and sim_bridge packages
STAMP = "compiled.json"  # in each package of COMPILED: {module: sha256 of its source when compiled}
PURE_ENV = "VTOL_PURE_PYTHON"


def folder_of(package: str) -> Path:
    return ROOT.joinpath(*package.split("."))


def compiled_names() -> list[str]:
    """Every module of :data:`COMPILED` as ``package.module``, in order."""
    return [f"{p}.{n}" for p, names in COMPILED.items() for n in names]


def source_hash_of(source: bytes) -> str:
    return hashlib.sha256(source).hexdigest()


def source_hash(path: Path) -> str:
    return source_hash_of(path.read_bytes())


def compiled_files(folder: Path, name: str) -> list[Path]:
    """The extension modules built from ``folder/name.py`` (one per ABI suffix)."""
    return [folder / f"{name}{suffix}" for suffix in importlib.machinery.EXTENSION_SUFFIXES
            if (folder / f"{name}{suffix}").exists()]  # fmt: skip


def stale(folder: Path, names: tuple[str, ...] = CORE) -> list[str]:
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
    """Finds each module of ``sources`` (``package.module``: its source file) at its source, ahead of the compiled
    module beside it: whatever imports one first, and in whatever order, every one of them runs as Python."""

    def __init__(self, sources: dict[str, Path]) -> None:
        self.sources = sources

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        source = self.sources.get(fullname)
        return None if source is None else importlib.util.spec_from_file_location(fullname, source)


def _use_sources(groups: dict[str, tuple[Path, tuple[str, ...]]]) -> list[str]:
    """From now on, import every module of ``groups`` (package: its folder and module names) from its source (a
    :class:`SourceFinder` first on ``sys.meta_path``, before anything imports them) when one anywhere is stale or
    ``VTOL_PURE_PYTHON`` is set; say so once on stderr when stale. Returns the modules that run compiled
    (``package.module``)."""
    built = {p: _built(folder, names) for p, (folder, names) in groups.items()}
    running = [f"{p}.{n}" for p, names in built.items() for n in names]
    old = [str(Path(*p.split(".")) / f"{n}.py") for p, (f, _) in groups.items() for n in _stale(f, built[p])]
    if not running or (not old and not os.environ.get(PURE_ENV)):
        return running  # nothing compiled, or a fresh build not refused
    if old:
        print(f"vtol-sitl: {', '.join(old)} changed since compiled; running every compiled module as Python "
              f"(make rebuilds them)", file=sys.stderr)  # fmt: skip
    sources = {f"{p}.{n}": folder / f"{n}.py" for p, (folder, names) in groups.items() for n in names}
    sys.meta_path.insert(0, SourceFinder(sources))
    return []


def use_sources_if_stale(package: str, folder: Path, names: tuple[str, ...] = CORE) -> list[str]:
    """:func:`_use_sources` for one package's ``names`` in ``folder``; returns the module names that run compiled."""
    return [n.rpartition(".")[2] for n in _use_sources({package: (folder, names)})]


_running: list[str] | None = None  # use_sources_if_any_stale's answer, once per process


def use_sources_if_any_stale() -> list[str]:
    """:func:`_use_sources` for every package of :data:`COMPILED` at once (all or none, across packages). The first
    call decides (``autopilot``'s import); later ones repeat its answer."""
    global _running
    if _running is None:
        _running = _use_sources({p: (folder_of(p), names) for p, names in COMPILED.items()})
    return _running
