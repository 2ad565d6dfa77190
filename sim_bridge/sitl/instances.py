"""Instance claims: a lock file per instance, and its ports checked free, so parallel test workers, benchmarks
and ``vtol-sitl --first-free`` never take the same instance. The plan itself (ports, usable numbers) is
:mod:`autopilot.wire.instance`.
"""

from __future__ import annotations

import fcntl
import os
import socket
import tempfile
from pathlib import Path
from typing import IO

from autopilot.wire.instance import MAX_INSTANCE, instance_ok, ports, slot

LOCK_DIR = Path(tempfile.gettempdir()) / "vtol-sitl-locks"


def ports_free(instance: int, gcs: bool = True) -> bool:
    """Every port of ``instance`` can be bound on loopback right now; with ``gcs=False`` only those the vehicle
    binds itself (the sim's UDP port and the autopilot's TCP server): a ground station already listening on its
    GCS ports is how a vehicle is meant to be met."""
    p = ports(instance)
    checks = [(socket.SOCK_DGRAM, p["sim"]), (socket.SOCK_STREAM, p["tcp"])]
    if gcs:
        checks += [(socket.SOCK_DGRAM, p["qgc"]), (socket.SOCK_DGRAM, p["mavsdk"])]
    for kind, port in checks:
        s = socket.socket(socket.AF_INET, kind)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        finally:
            s.close()
    return True


def core_for(instance: int, cpus: list[int]) -> int:
    """The pinning rule of a lockstep pair: the usable instances take the cores in turn (cpus[slot % n]), so a
    swarm that passes by 10, 20, ... still puts as many vehicles on each core."""
    return cpus[slot(instance) % len(cpus)]


def try_lock(path: Path) -> IO[str] | None:
    """The open lock file ``path`` with its exclusive lock held (closing it releases the lock), or None when
    another open file holds it."""
    fh = open(path, "w")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        return None
    return fh


def claim_instance(first: int, last: int = MAX_INSTANCE, core: int | None = None):
    """(instance, lock file) for the first instance in first..last whose lock we get and whose ports are free,
    so parallel pytest workers and benchmarks never clash; with ``core``, only instances :func:`core_for` puts
    on that core. Raises RuntimeError when none is free."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    cpus = sorted(os.sched_getaffinity(0))
    for i in range(first, last + 1):
        if not instance_ok(i) or (core is not None and core_for(i, cpus) != core):
            continue
        fh = try_lock(LOCK_DIR / f"instance-{i}.lock")
        if fh is None:
            continue
        if ports_free(i):
            return i, fh
        fh.close()
    raise RuntimeError(f"no free vtol-sitl instance in {first}..{last}")


def claim_instances(count: int, first: int, last: int = MAX_INSTANCE) -> list:
    """[(instance, lock file)] for ``count`` consecutive usable instances in first..last, all claimed as
    :func:`claim_instance` claims one.
    Raises RuntimeError when no such block is free."""
    for base in range(first, last - count + 2):
        held = []
        for i in range(base, base + count):
            try:
                held.append(claim_instance(i, i))
            except RuntimeError:
                break
        if len(held) == count:
            return held
        for _i, fh in held:
            fh.close()
    raise RuntimeError(f"no {count} consecutive free vtol-sitl instances in {first}..{last}")
