"""A fork server for the launcher's processes: the sim and the autopilot start as forks of one process that has
already imported them, instead of as new interpreters that each import NumPy, pymavlink's dialect and the flight
core again.

Why: a vehicle's imports cost 0.3–0.4 s of CPU per process on a 2-core VM, and a test suite starts about 290 of
them (``docs/performance.md``). Forking a process that holds them costs a few milliseconds. Android's zygote and
Python's own ``multiprocessing`` forkserver do the same.

How: :class:`Zygote` starts ``python -m sim_bridge.sitl.zygote FD`` once per launching process, on first use,
with one end of a socket pair. The server imports :data:`PRELOAD`, freezes its heap (``gc.freeze``, so that the
children's collector never writes to the shared pages), then serves one JSON line per request: fork, and in the
child the request's session (``setsid``), log file (stdout and stderr), ``/dev/null`` as stdin, working directory,
environment and arguments, then the module's ``__main__`` as ``python -m`` runs it, its exit handlers, and its exit
code. It answers with the pid, reaps each child and sends its exit code by the request's id
(``os.waitstatus_to_exitcode``: negative for a signal, as ``subprocess`` reports it; an id, since a reaped child's
pid may be reused). :class:`ZygoteProcess` is the launcher's handle: ``pid``, ``poll``, ``wait``, ``send_signal``,
``terminate``, ``kill`` and ``returncode``, as ``subprocess.Popen`` has them; it signals through a pidfd.

Lifetime: the server ends with its starter (``VTOL_PARENT_PID``, :mod:`autopilot.wire.lifetime`) and when its
socket closes; each child ends with the server, so a child still ends with the process that asked for it.

When it is not used (:func:`usable`): ``VTOL_ZYGOTE=off``; not Linux; or the request's environment differs from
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
SERVER_TITLE: list[str] = []  # the server's command line (its title between forks)


def _import_env(env: Mapping[str, str]) -> dict[str, str]:
    """The variables of ``env`` that an import may read: what must match for a fork to equal a new interpreter."""
    keep = ("PYTHON", "VTOL_", "MAVLINK", "OPENBLAS", "OMP_", "MKL_", "LD_")
    return {k: v for k, v in {**_DEFAULTS, **env}.items() if k.startswith(keep) and k not in _RUNTIME_VTOL}


def enabled() -> bool:
    """Linux (fork, PR_SET_PDEATHSIG), unless ``VTOL_ZYGOTE`` turns it off."""
    off = os.environ.get(ZYGOTE_ENV, "").lower() in ("off", "0", "no", "false")
    return sys.platform.startswith("linux") and not off


# -- the server ----------------------------------------------------------------------------------------------------
def _child(req: dict[str, Any]) -> int:
    """In the forked child: the request's process, then its exit code."""
    os.setsid()
    fd = os.open(req["log"], os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    os.chdir(req["cwd"])
    # Its parent is this server (its pid, not getppid(): a server gone by now must not leave an orphan bound to
    # whoever adopted it; die_with_parent then finds the parent changed and ends the child).
    env = {**_DEFAULTS, **req["env"], "VTOL_PARENT_PID": str(req["server"])}
    os.environ.clear()
    os.environ.update(env)
    import runpy

    atexit._clear()  # (the server registers none; a child runs its own)
    sys.argv = [req["module"], *req["args"]]
    code: Any = 0
    try:
        runpy.run_module(req["module"], run_name="__main__", alter_sys=True)
    except SystemExit as exc:
        code = exc.code
    except BaseException:
        import traceback

        traceback.print_exc()
        code = 1
    atexit._run_exitfuncs()
    _flush_open_files()
    if code is None:
        code = 0
    elif not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    return code


def _flush_open_files() -> None:
    """What a new interpreter's exit does and ``os._exit`` does not: every file still open flushed (a process that
    ends by an exception leaves its writers to the interpreter). The heap is unfrozen first, since a process that froze
    its start-up (``autopilot.wire.heap``) froze the files it opened then."""
    import gc
    import io

    gc.unfreeze()
    for obj in gc.get_objects():
        if isinstance(obj, (io.BufferedWriter, io.BufferedRandom, io.TextIOWrapper)) and not obj.closed:
            try:
                obj.flush()
            except Exception:  # (a stream whose descriptor is gone: nothing to keep)
                pass


def _title(text: str) -> None:
    try:
        import setproctitle
    except ImportError:
        return
    setproctitle.setproctitle(text)


def _fork(req: dict[str, Any], keep_out: list[int]) -> int:
    req["server"] = os.getpid()
    # The child's title before the fork, so that it has it from its first instant: ps and /proc/PID/cmdline show
    # what a new interpreter would (the server's command line otherwise); then the server's own again.
    _title(" ".join([req["python"], "-m", req["module"], *req["args"]]))
    pid = os.fork()
    if pid:
        _title(" ".join(SERVER_TITLE))
        return pid
    code = 1
    try:
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        for fd in keep_out:
            os.close(fd)
        code = _child(req)
    except BaseException:
        import traceback

        traceback.print_exc()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:
                pass
        os._exit(code)


def _send(sock: socket.socket, msg: dict[str, Any]) -> None:
    sock.sendall((json.dumps(msg) + "\n").encode())


def _reap(sock: socket.socket, children: dict[int, int]) -> None:
    """Every child that has ended, reaped and reported by its request's id (its pid may be reused from now on)."""
    while True:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        _send(sock, {"exit": children.pop(pid, -1), "code": os.waitstatus_to_exitcode(status)})


def serve(fd: int) -> None:
    """The server's loop on socket ``fd``: one request per line, until the socket closes."""
    import gc
    import importlib

    from autopilot.wire.lifetime import die_with_parent

    die_with_parent()
    sock = socket.socket(fileno=fd)
    start_env = _import_env(os.environ)  # before the imports set their defaults
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except Exception:  # the child imports it again and reports what is wrong
            pass
    SERVER_TITLE[:] = [sys.executable, "-m", "sim_bridge.sitl.zygote", str(fd)]
    _title(" ".join(SERVER_TITLE))  # (setproctitle claims the memory of argv and environ once, here)
    gc.collect()
    gc.freeze()
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)  # a handler, so SIGCHLD writes to the wake-up pipe
    _send(sock, {"ready": os.getpid(), "env": start_env})
    buf = b""
    children: dict[int, int] = {}  # pid -> the id of the request that started it
    while True:
        try:
            ready = select.select([sock, wake_r], [], [])[0]
        except InterruptedError:
            continue
        if wake_r in ready:
            os.read(wake_r, 4096)
        _reap(sock, children)
        if sock not in ready:
            continue
        data = sock.recv(1 << 16)
        if not data:
            return
        buf += data
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            req = json.loads(line)
            try:
                pid = _fork(req, [sock.fileno(), wake_r, wake_w])
                children[pid] = req["id"]
                _send(sock, {"id": req["id"], "pid": pid})
            except OSError as exc:
                _send(sock, {"id": req["id"], "error": str(exc)})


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
        cmd = [sys.executable, "-m", "sim_bridge.sitl.zygote", str(theirs.fileno())]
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
        ready = self._until(lambda: self._ready is not None, START_S)
        if not ready:
            self.close()
            raise ZygoteError("the fork server did not start")
        self.env = self._ready_env

    _ready: int | None = None
    _ready_env: dict[str, str] = {}

    def usable(self, env: Mapping[str, str]) -> bool:
        """True when a fork of the server equals a new interpreter started with ``env``."""
        return self.alive and _import_env(env) == self.env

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
                self._ready, self._ready_env = msg["ready"], msg["env"]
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
    z = Zygote.shared(env)
    if z is None or not z.usable(env):
        return None
    try:
        return z.spawn(module, args, env, log)
    except ZygoteError:
        return None


if __name__ == "__main__":
    serve(int(sys.argv[1]))
