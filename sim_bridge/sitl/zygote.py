"""A fork server for the launcher's processes: the sim and the autopilot start as forks of one process that has
already imported them, instead of as new interpreters that each import NumPy, pymavlink's dialect and the flight
core again.

Why: a vehicle's imports cost 0.3–0.4 s of CPU per process on a 2-core VM, and a test suite starts about 290 of
them (``docs/performance.md``). Forking a process that holds them costs a few milliseconds. Android's zygote and
Python's own ``multiprocessing`` forkserver do the same.

How: :class:`Zygote` starts ``python -m sim_bridge.sitl.zygote_server FD`` (:mod:`.zygote_server`) once per
launching process and import environment, on first use, with one end of a socket pair. The server imports
:data:`PRELOAD`, freezes its heap (``gc.freeze``, so that the children's collector never writes to the shared
pages), then serves one JSON line per request: fork, and in the child the request's session (``setsid``), log file
(stdout and stderr), ``/dev/null`` as stdin, working directory, environment and arguments, then the module's
``__main__`` as ``python -m`` runs it, its exit handlers, and its exit code. It answers with the pid, reaps each
child and sends its exit code by the request's id (``os.waitstatus_to_exitcode``: negative for a signal, as
``subprocess`` reports it; an id, since a reaped child's pid may be reused). :class:`ZygoteProcess` is the
launcher's handle: ``pid``, ``poll``, ``wait``, ``send_signal``, ``terminate``, ``kill`` and ``returncode``, as
``subprocess.Popen`` has them; it signals through a pidfd.

Lifetime: the server ends with its starter (``VTOL_PARENT_PID``, :mod:`autopilot.wire.lifetime`) and when its
socket closes; each child ends with the server, so a child still ends with the process that asked for it.

When it is not used (:func:`start`): ``VTOL_ZYGOTE=off``; not Linux; or the request's environment differs from
the server's in a variable read at import time (``PYTHON*``, ``VTOL_*`` but the parent pid and the profile folder,
``MAVLINK*``, the BLAS thread counts): the import already happened with the server's. Then the launcher starts an
interpreter, as before.
"""

from __future__ import annotations

import atexit
import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Mapping
from typing import Any

ZYGOTE_ENV = "VTOL_ZYGOTE"  # "off" (or 0, no, false): the launcher starts interpreters
MODULES = ("autopilot", "sim_bridge.sim")  # what the launcher starts through it
# What a running sim and autopilot import (their `python -X importtime` lists): the entry points pull the rest.
PRELOAD = (
    "autopilot.shell.cli",
    "autopilot.shell.vehicle",
    "autopilot.shell.services",
    "sim_bridge.sim.cli",
    "sim_bridge.sim.process",
)
# What the modules set when missing, before NumPy and pymavlink load (both processes' entry points, the dialect)
_DEFAULTS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MAVLINK20": "1"}
_RUNTIME_VTOL = ("VTOL_PARENT_PID", "VTOL_PROFILE_DIR")  # read by the child when it runs, not when it imports
START_S = 30.0  # wall: the server's imports on a loaded machine


def _import_env(env: Mapping[str, str]) -> dict[str, str]:
    """The variables of ``env`` that an import may read: what must match for a fork to equal a new interpreter."""
    keep = ("PYTHON", "VTOL_", "MAVLINK", "OPENBLAS", "OMP_", "MKL_", "LD_")
    return {k: v for k, v in {**_DEFAULTS, **env}.items() if k.startswith(keep) and k not in _RUNTIME_VTOL}


def enabled() -> bool:
    """Linux (fork, PR_SET_PDEATHSIG), unless ``VTOL_ZYGOTE`` turns it off."""
    off = os.environ.get(ZYGOTE_ENV, "").lower() in ("off", "0", "no", "false")
    return sys.platform.startswith("linux") and not off


def _send(sock: socket.socket, msg: dict[str, Any]) -> None:
    sock.sendall((json.dumps(msg) + "\n").encode())


# -- the launcher's side -------------------------------------------------------------------------------------------
class ZygoteError(RuntimeError):
    pass


class Zygote:
    """The launching process's server: started on first use, shared by its threads."""

    _mine: dict[tuple, Zygote] = {}  # this process's servers, by the import environment they started with
    _mine_lock = threading.Lock()
    MAX_SERVERS = 4  # environments kept at once (a test's changed variable starts one more; the oldest goes)

    @classmethod
    def shared(cls, env: Mapping[str, str]) -> Zygote | None:
        """This process's server for ``env`` (started now if need be); None when it cannot start."""
        key = tuple(sorted(_import_env(env).items()))
        with cls._mine_lock:
            z = cls._mine.get(key)
            if z is not None and z.pid_owner == os.getpid() and z.alive:
                return z
            if len(cls._mine) >= cls.MAX_SERVERS:
                cls._mine.pop(next(iter(cls._mine))).close()
            try:
                z = cls(env)
            except (OSError, ZygoteError, ValueError):
                return None
            if not cls._mine:
                atexit.register(cls.close_all)  # reaped at exit (its CPU, and its children's, counted here)
            cls._mine[key] = z
            return z

    @classmethod
    def close_all(cls) -> None:
        """This process's servers closed (each ends its children, as its starter's exit would)."""
        with cls._mine_lock:
            for z in cls._mine.values():
                if z.pid_owner == os.getpid():  # (a fork of this process holds copies it did not start)
                    z.close()
            cls._mine.clear()

    def __init__(self, env: Mapping[str, str]) -> None:
        """A server started with ``env`` (the environment its children are asked for, which binds it to this
        process: ``VTOL_PARENT_PID``)."""
        self.pid_owner = os.getpid()
        mine, theirs = socket.socketpair()
        env = {**_DEFAULTS, **env}
        cmd = [sys.executable, "-m", "sim_bridge.sitl.zygote_server", str(theirs.fileno())]
        self.proc = subprocess.Popen(
            cmd, pass_fds=(theirs.fileno(),), env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL
        )
        theirs.close()
        self.sock = mine
        self.lock = threading.Lock()
        self.codes: dict[int, int] = {}
        self.replies: dict[int, dict[str, Any]] = {}
        self._buf = b""
        self._next_id = 0
        self.alive = True
        self._ready = False
        if not self._until(lambda: self._ready, START_S):
            self.close()
            raise ZygoteError("the fork server did not start")

    # -- messages (under the lock) --------------------------------------------------------------------
    def _read(self, timeout_s: float) -> None:
        if not self.alive:
            return
        if not select.select([self.sock], [], [], max(timeout_s, 0.0))[0]:
            return
        try:
            data = self.sock.recv(1 << 16)
        except OSError:
            data = b""
        if not data:
            self.alive = False
            return
        self._buf += data
        while b"\n" in self._buf:
            line, self._buf = self._buf.split(b"\n", 1)
            msg = json.loads(line)
            if "exit" in msg:
                self.codes[msg["exit"]] = msg["code"]  # by request id: a pid may be reused, an id is not
            elif "ready" in msg:
                self._ready = True
            else:
                self.replies[msg["id"]] = msg

    def _until(self, done: Any, timeout_s: float) -> bool:
        """Read until ``done()`` (at least once: a zero timeout reads what is waiting), for up to ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while not done():
            left = end - time.monotonic()
            if not self.alive:
                return False
            self._read(min(max(left, 0.0), 0.05))
            if left <= 0:
                return bool(done())
        return True

    # -- requests -------------------------------------------------------------------------------------
    def spawn(self, module: str, args: list[str], env: Mapping[str, str], log: str) -> ZygoteProcess:
        with self.lock:
            self._next_id += 1
            rid = self._next_id
            req = {"id": rid, "module": module, "args": args, "env": dict(env), "cwd": os.getcwd(), "log": log,
                   "python": sys.executable}  # fmt: skip
            try:
                _send(self.sock, req)
            except OSError as exc:
                self.alive = False
                raise ZygoteError(f"the fork server is gone: {exc}") from None
            if not self._until(lambda: rid in self.replies, START_S):
                raise ZygoteError("the fork server did not answer")
            reply = self.replies.pop(rid)
        if "pid" not in reply:
            raise ZygoteError(reply.get("error", "fork failed"))
        return ZygoteProcess(self, reply["pid"], rid, [module, *args])

    def exit_code(self, rid: int, timeout_s: float) -> int | None:
        """The exit code of request ``rid``'s child once the server has reaped it (waiting up to ``timeout_s``), else
        None; read once."""
        with self.lock:
            self._until(lambda: rid in self.codes or not self.alive, timeout_s)
            return self.codes.pop(rid, None)

    def close(self) -> None:
        self.alive = False
        try:
            self.sock.close()
        except OSError:
            pass
        try:
            self.proc.wait(5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


class ZygoteProcess:
    """A process the server forked, with ``subprocess.Popen``'s handle. Its exit code comes from the server; it is
    signalled through a pidfd (Linux's process handle, opened when it started), never by pid: the server reaps it at
    once, so its pid may belong to another process by the time the launcher learns of the exit."""

    def __init__(self, zygote: Zygote, pid: int, rid: int, args: list[str]) -> None:
        self.zygote, self.pid, self.rid, self.args = zygote, pid, rid, args
        self.returncode: int | None = None
        try:
            self._pidfd: int | None = os.pidfd_open(pid)
        except OSError:  # gone already (its exit code is on its way), or a kernel without pidfds
            self._pidfd = None

    def _ended(self) -> bool:
        """The process has ended (by its pidfd; without one, by its pid)."""
        if self._pidfd is not None:
            return bool(select.select([self._pidfd], [], [], 0)[0])
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            pass
        return False

    def _code(self, timeout_s: float) -> int | None:
        code = self.zygote.exit_code(self.rid, timeout_s)
        if code is None and not self.zygote.alive and self._ended():
            code = -signal.SIGTERM  # the server went first: its children had SIGTERM (PR_SET_PDEATHSIG)
        if code is not None:
            self.returncode = code
            self._close()
        return code

    def poll(self) -> int | None:
        if self.returncode is None:
            self._code(0.0)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        while self.returncode is None:
            left = 1.0 if end is None else end - time.monotonic()
            if left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
            self._code(min(left, 0.05))
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is not None:
            return
        try:
            if self._pidfd is not None:
                signal.pidfd_send_signal(self._pidfd, sig)
            else:
                os.kill(self.pid, sig)
        except ProcessLookupError:
            pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def _close(self) -> None:
        if self._pidfd is not None:
            os.close(self._pidfd)
            self._pidfd = None

    def __del__(self) -> None:
        self._close()


def start(module: str, args: list[str], env: Mapping[str, str], log: str) -> ZygoteProcess | None:
    """``python -m module args`` as a fork of this process's server, or None when it cannot be (:mod:`the rules
    above <sim_bridge.sitl.zygote>`): the caller then starts an interpreter."""
    if module not in MODULES or not enabled():
        return None
    z = Zygote.shared(env)  # (a server of this import environment: a fork of it is a new interpreter with env)
    if z is None:
        return None
    try:
        return z.spawn(module, args, env, log)
    except ZygoteError:
        return None
