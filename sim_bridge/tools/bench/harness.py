"""What every bench measurement shares: claimed instances, a scratch folder, the GCS drain and the lines the
processes print (``vtol-sim: summary``, ``vtol-autopilot: loop stats``)."""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

from autopilot.wire.instance import ports
from sim_bridge.sitl.instances import claim_instance as launcher_claim
from sim_bridge.sitl.launcher import Instance

from .machine import cpu_busy

FIRST_BENCH_INSTANCE = 61
LOOP_STATS_RE = re.compile(r"^vtol-autopilot: loop stats (\{.*\})\s*$", re.M)
SIM_SUMMARY_RE = re.compile(r"^vtol-sim: summary (\{.*\})\s*$", re.M)


class BenchError(RuntimeError):
    pass


def claim_instance(first: int = FIRST_BENCH_INSTANCE, last: int = 99, core: int | None = None):
    """The SITL instance claim (locks shared with the pytest plugin), as a BenchError when none is free."""
    try:
        return launcher_claim(first, last, core)
    except RuntimeError as exc:
        raise BenchError(str(exc)) from None


class Drain:
    """A UDP socket bound on the GCS port the autopilot sends to, emptied by a thread every few ms.

    Like a ground station's event loop it reads in batches: it does not sleep in recv(), so a datagram from the
    autopilot never has to wake it (a wake-up would land on the pinned pair's core). The thread keeps off the
    cores in ``avoid`` when there is another one."""

    PERIOD_S = 0.005

    def __init__(self, port: int, avoid: set[int] | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.packets = 0
        self.bytes = 0
        self.avoid = avoid or set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        others = set(os.sched_getaffinity(0)) - self.avoid
        if others:
            try:
                os.sched_setaffinity(0, others)  # pid 0 from a thread: this thread only (Linux)
            except OSError:
                pass
        while True:
            stop = self._stop.wait(self.PERIOD_S)
            while True:
                try:
                    data = self.sock.recv(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    return
                self.packets += 1
                self.bytes += len(data)
            if stop:
                return

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.sock.close()


def wait_for(pred, timeout_s: float, what: str, inst: Instance | None = None) -> None:
    end = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > end:
            raise BenchError(f"timed out waiting for {what}")
        if inst is not None and inst.dead():
            dead = inst.dead()[0]
            raise BenchError(f"{dead} exited early (code {inst.procs[dead].returncode}):\n{inst.tail(dead)}")
        time.sleep(0.02)


def json_line(regex: re.Pattern, path: Path, what: str) -> dict:
    m = None
    try:
        matches = list(regex.finditer(path.read_text(errors="replace")))
        m = matches[-1] if matches else None
    except OSError:
        pass
    if m is None:
        raise BenchError(f"no {what} line in {path}")
    return json.loads(m.group(1))


class Run:
    """A claimed instance, a scratch folder and a GCS drain; cleaned up on exit."""

    def __init__(self, prefer_idle_core: bool = False, spin_us: int = 0) -> None:
        self.spin_us = spin_us
        core = None
        if prefer_idle_core:
            busy = cpu_busy()
            core = min(busy, key=busy.get) if busy else None
        try:
            self.index, self._lock = claim_instance(core=core)
        except BenchError:
            self.index, self._lock = claim_instance()
        self.root = Path(tempfile.mkdtemp(prefix=f"vtol-bench-{self.index}-"))
        self.inst: Instance | None = None
        self.drain: Drain | None = None

    @property
    def cores(self) -> dict[str, int]:
        """The cores the launcher pins this instance's sim and autopilot to in lockstep."""
        return Instance(self.index, self.root, self.root, spin_us=self.spin_us).cores()

    def __enter__(self) -> Run:
        try:
            self.drain = Drain(ports(self.index)["qgc"], avoid=set(self.cores.values()))
        except BaseException:
            self.__exit__()
            raise
        return self

    def instance(self, **kw) -> Instance:
        self.inst = Instance(self.index, self.root / "logs", self.root / "state", **kw)
        return self.inst

    def __exit__(self, *_exc) -> None:
        if self.inst is not None:
            self.inst.stop()
        if self.drain is not None:
            self.drain.close()
        self._lock.close()
        shutil.rmtree(self.root, ignore_errors=True)
