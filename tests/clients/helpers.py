"""Helpers of the third-party client tests: a console driver for MAVProxy, a vehicle clock over pymavlink,
and free ports. Nothing here replaces the clients: they run unmodified, as users run them."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

# The pace (paced lockstep, vehicle seconds per wall second) the client tests fly at. The clients' own timeouts and
# the vehicle's link failsafes (FS_GCS_TIMEOUT, RC_OVERRIDE_TIME, OFB_LOSS_T) are wall time, so a faster vehicle
# only answers sooner; the pace is bounded by what a client's own process reads (MAVProxy's console parses every
# message in Python) and by the tests whose clients sleep on wall time (those keep their own).
CLIENT_SPEED = 8.0


def free_tcp_port() -> int:
    """A TCP port free now on 127.0.0.1 (for mavsdk_server's gRPC endpoint)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def before_cleanup(out: str) -> str:
    """MAVProxy's output up to its clean-up at exit. mavproxy.py unloads its modules while its main_loop thread (a
    daemon) may still be in an iteration, which can then raise, its traceback cut off as the interpreter exits:
    MAVProxy's own exit race (seen under load), not something the vehicle did."""
    i = out.find("Unloading module ")
    return out if i < 0 else out[:i]


def start_mavsdk_server(server: Path, url: str, log: Path) -> tuple[subprocess.Popen, int]:
    """MAVSDK's own ``mavsdk_server`` on ``url`` (the vehicle's MAVSDK stream), output to ``log``; (process, its gRPC
    port). Stop it with :func:`stop_process`."""
    port = free_tcp_port()
    with open(log, "wb") as fh:
        proc = subprocess.Popen(
            [str(server), "-p", str(port), url],
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    return proc, port


def stop_process(proc: subprocess.Popen, wait_s: float = 5.0) -> None:
    """Terminate, wait, then kill the process group of a process this test started."""
    if proc.poll() is not None:
        return
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            proc.send_signal(sig)
        try:
            proc.wait(wait_s)
            return
        except subprocess.TimeoutExpired:
            continue


@contextmanager
def read_meanwhile(client) -> Iterator[None]:
    """``client`` (a :class:`~gcs_scripts.client.VehicleClient` the test watches the flight with) read in a thread
    while the block drives another ground station, as a ground station reads its link all the time. A TCP client
    holds the lockstep clock (lossless lockstep) while it does not read; unread, it would stop the vehicle until
    it counted as silent. The block must not call ``client`` itself (its ``state`` may be looked at)."""
    stop = threading.Event()

    def read() -> None:
        while not stop.is_set():
            client.pump(0.05)

    reader = threading.Thread(target=read, name="read-meanwhile", daemon=True)
    reader.start()
    try:
        yield
    finally:
        stop.set()
        reader.join(10.0)


class VehicleClock:
    """The vehicle's time (``time_boot_ms``) read from a pymavlink connection without blocking.

    ``drain()`` reads every message waiting on the connection (bounded, in case a fast vehicle never lets the
    socket run empty) and keeps the newest ``time_boot_ms`` of the vehicle's GLOBAL_POSITION_INT or
    SYSTEM_TIME."""

    TYPES = ("GLOBAL_POSITION_INT", "SYSTEM_TIME")

    def __init__(self, conn, sysid: int) -> None:
        self.conn = conn
        self.sysid = sysid
        self.time_s = float("nan")
        self.alt_m = float("nan")

    def drain(self, max_msgs: int = 2000) -> float:
        for _ in range(max_msgs):
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                break
            if msg.get_srcSystem() != self.sysid or msg.get_type() not in self.TYPES:
                continue
            self.time_s = msg.time_boot_ms / 1000.0
            if msg.get_type() == "GLOBAL_POSITION_INT":
                self.alt_m = msg.relative_alt / 1000.0
        return self.time_s


class Console:
    """A program driven over its console through pipes: ``send(line)``, ``expect(regex)``.

    Every output line is kept (and written to ``log_path``); ``expect`` searches the lines after a mark, so
    an answer is never confused with an older line. Every wait has a wall-clock timeout and fails with the
    console's last lines."""

    def __init__(self, cmd: list[str], cwd: Path, env: dict, log_path: Path, name: str) -> None:
        self.name = name
        self.log_path = log_path
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._log = open(log_path, "w", encoding="utf-8")
        self.proc = subprocess.Popen(
            cmd,
            cwd=cwd,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            encoding="utf-8",
            errors="replace",
            bufsize=1,
            start_new_session=True,
        )
        self._reader = threading.Thread(target=self._read, name=f"{name}-stdout", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            with self._cond:
                self.lines.append(line)
                self._log.write(line + "\n")
                self._log.flush()
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def mark(self) -> int:
        with self._cond:
            return len(self.lines)

    def send(self, line: str) -> int:
        """Write one command line; returns the mark to expect its answer from."""
        mark = self.mark()
        if self.proc.poll() is not None:
            self.fail(f"cannot send {line!r}: exited with code {self.proc.returncode}")
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return mark

    def tail(self, n: int = 40) -> str:
        with self._cond:
            return "\n".join(self.lines[-n:])

    def fail(self, what: str):
        pytest.fail(
            f"{self.name}: {what}\n--- {self.name} output (last lines; all in {self.log_path}) ---\n{self.tail()}",
            pytrace=False,
        )

    def expect(self, pattern: str, timeout_s: float, since: int = 0, what: str | None = None) -> re.Match:
        """The first match of ``pattern`` in a line after mark ``since``; fails after ``timeout_s`` wall seconds."""
        rx = re.compile(pattern)
        end = time.monotonic() + timeout_s
        pos = since
        with self._cond:
            while True:
                while pos < len(self.lines):
                    m = rx.search(self.lines[pos])
                    pos += 1
                    if m:
                        return m
                if self.proc.poll() is not None and not self._reader.is_alive():
                    self.fail(f"exited (code {self.proc.returncode}) before {what or pattern!r} appeared")
                left = end - time.monotonic()
                if left <= 0:
                    self.fail(f"{what or pattern!r} not seen within {timeout_s:g} s")
                self._cond.wait(min(left, 0.5))

    def output(self) -> str:
        with self._cond:
            return "\n".join(self.lines)

    def close(self, exit_line: str | None = None, wait_s: float = 10.0) -> int | None:
        """Ask the program to exit (``exit_line`` if given, then end of input), wait, then terminate and kill."""
        try:
            if exit_line is not None and self.proc.poll() is None:
                self.proc.stdin.write(exit_line + "\n")
                self.proc.stdin.flush()
            self.proc.stdin.close()
        except (BrokenPipeError, OSError):
            pass
        try:
            self.proc.wait(wait_s)
        except subprocess.TimeoutExpired:
            stop_process(self.proc)
        self._reader.join(5.0)
        self._log.close()
        return self.proc.returncode


def short_flight(client, alt_m: float = 3.0) -> None:
    """Arm, climb to ``alt_m``, hold a second, land and disarm: one onboard log on the vehicle."""
    client.wait_ready(vehicle_s=30.0)
    client.arm()
    client.takeoff(alt_m)
    client.wait_altitude(alt_m, 0.3, hold_s=1.0, vehicle_s=30.0)
    client.land()
    client.wait_landed(vehicle_s=60.0)
