"""The launcher's fork server (sim_bridge/sitl/zygote.py): a forked vehicle flies exactly as a new interpreter does,
its handle reports what ``subprocess.Popen`` would, and it ends with the process that asked for it."""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from gcs_scripts.tlogframes import by_pymavlink
from sim_bridge.sitl.launcher import Instance
from sim_bridge.sitl.pytest_plugin import claim_instance
from sim_bridge.sitl.zygote import ZYGOTE_ENV, Zygote, ZygoteProcess
from sim_bridge.tools.same_flight import WALL_FIELDS

pytestmark = pytest.mark.sitl

FLIGHT_S = 12.0


def fly(root: Path, flight_s: float = FLIGHT_S, speed: float = 0.0) -> tuple[type, bytes, list]:
    """A seeded lockstep flight (take-off to 5 m): the processes' handle type, the truth file, the tlog."""
    index, lock = claim_instance()
    truth = root / "truth.csv"
    inst = Instance(index, root / "logs", root / "state", speed=speed, sim_args=["--duration", f"{flight_s:g}",
                    "--truth-csv", str(truth)], autopilot_args=["--script", "arm@1,takeoff:5@1.5"])  # fmt: skip
    try:
        inst.start()
        kind = type(inst.procs["sim"])
        assert inst.procs["sim"].wait(120) == 0, inst.tail("sim")
    finally:
        inst.stop()
        lock.close()
    (tlog,) = (root / "logs").glob("*.tlog")
    return kind, truth.read_bytes(), tlog_content(tlog)


def tlog_content(path: Path) -> list:
    """Every message from the sim's first frame on, with its time from that frame, less what follows the wall clock:
    the HEARTBEATs before it (one a wall second until the sim answers, however long its start takes) and the fields
    ``same_flight`` leaves out (SYS_STATUS's load and task overruns, SYSTEM_TIME's calendar time). NaN compared as
    text."""
    rows, t0 = [], None
    for m in by_pymavlink(path):
        d = m.to_dict()
        kind = d["mavpackettype"]
        if t0 is None and kind != "SIM_STATE":
            continue
        for name in WALL_FIELDS.get(kind, ()):
            del d[name]
        t0 = m._timestamp if t0 is None else t0
        rows.append((round(m._timestamp - t0, 6), repr(sorted(d.items()))))
    return rows


@pytest.fixture(autouse=True)
def zygote_on(monkeypatch):
    """These tests are about the fork server: on, whatever the caller's environment says."""
    monkeypatch.delenv(ZYGOTE_ENV, raising=False)


def test_a_forked_vehicle_flies_as_a_new_interpreter(tmp_path, monkeypatch):
    forked = fly(tmp_path / "forked")
    monkeypatch.setenv(ZYGOTE_ENV, "off")
    fresh = fly(tmp_path / "fresh")
    assert forked[0] is ZygoteProcess and fresh[0] is subprocess.Popen
    assert forked[1] == fresh[1] and forked[1].count(b"\n") > FLIGHT_S * 100  # the truth, bit for bit
    assert len(forked[2]) > 1000 and forked[2] == fresh[2]  # every message the autopilot sent and logged


def test_the_handle_reports_exit_codes_signals_and_timeouts(tmp_path):
    index, lock = claim_instance()
    try:
        bad = Instance(index, tmp_path / "bad", tmp_path / "state", autopilot_args=["--no-such-option"])
        bad.start(("autopilot",))
        proc = bad.procs["autopilot"]
        assert isinstance(proc, ZygoteProcess)
        assert proc.wait(60) == 2 and proc.poll() == 2 and proc.returncode == 2  # argparse's usage error
        assert "unrecognized arguments: --no-such-option" in bad.tail("autopilot", 1)
        sim = Instance(index, tmp_path / "sim", tmp_path / "state")
        sim.start(("sim",))  # waits for an autopilot that never comes
        proc = sim.procs["sim"]
        words = open(f"/proc/{proc.pid}/cmdline", "rb").read().replace(b"\0", b" ").split()
        assert words[1:5] == [b"-m", b"sim_bridge.sim", b"--instance", str(index).encode()], words  # as ps shows it
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(0.3)
        assert proc.poll() is None
        proc.kill()
        assert proc.wait(10) == -signal.SIGKILL and proc.poll() == -signal.SIGKILL
        proc.kill()  # a second kill of a reaped process is nothing, as with Popen
    finally:
        lock.close()


MIDDLE = """
import sys
from pathlib import Path
from sim_bridge.sitl.launcher import Instance
from sim_bridge.sitl.pytest_plugin import claim_instance
index, lock = claim_instance()
inst = Instance(index, Path(sys.argv[1]), Path(sys.argv[1]))
inst.start(("sim",))
print(type(inst.procs["sim"]).__name__, inst.procs["sim"].pid, flush=True)
sys.stdin.read()
"""


def test_a_fork_ends_with_the_process_that_asked_for_it(tmp_path):
    middle = subprocess.Popen([sys.executable, "-c", MIDDLE, str(tmp_path)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)  # fmt: skip
    pidfd = None
    try:
        kind, pid = middle.stdout.readline().split()
        pidfd = os.pidfd_open(int(pid))  # readable once the process has ended (a parent is not needed)
        assert kind == "ZygoteProcess" and not select.select([pidfd], [], [], 0)[0]
        middle.kill()
        middle.wait(10)
        assert select.select([pidfd], [], [], 10)[0], "the sim outlived the process that started it"
    finally:
        middle.kill()
        if pidfd is not None:
            if not select.select([pidfd], [], [], 0)[0]:
                signal.pidfd_send_signal(pidfd, signal.SIGKILL)
            os.close(pidfd)


def test_a_reused_pid_is_not_taken_for_the_old_process_that_had_it():
    """The server reaps a child at once, so its pid may come back for a later child: exit codes are keyed by the
    request, and the handle signals through a pidfd (here: a process of this test's own, standing in for both)."""
    z = object.__new__(Zygote)
    ours, server = socket.socketpair()
    z.sock, z.lock, z.codes, z.replies, z._buf, z.alive = ours, threading.Lock(), {}, {}, b"", True
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        server.sendall(
            b'{"id": 1, "pid": %d}\n{"exit": 1, "code": 0}\n{"id": 2, "pid": %d}\n' % (sleeper.pid, sleeper.pid)
        )
        with z.lock:
            z._until(lambda: 2 in z.replies, 5.0)
        old = ZygoteProcess(z, sleeper.pid, 1, ["old"])
        new = ZygoteProcess(z, sleeper.pid, 2, ["new"])
        assert old.poll() == 0 and new.poll() is None  # the same pid, two processes
        old.kill()  # the old one has ended: nothing is sent, whatever has its pid now
        assert sleeper.poll() is None
        new.kill()  # the live one, through its pidfd
        assert sleeper.wait(10) == -signal.SIGKILL
    finally:
        sleeper.kill()
        sleeper.wait()
        ours.close()
        server.close()
