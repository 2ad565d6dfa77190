"""The fork server of :mod:`.zygote` (``python -m sim_bridge.sitl.zygote_server FD``): it imports what the sim and
the autopilot import, then forks one child per request read from socket ``FD`` and reports each child's exit.
What a child gets, and why it is the same as a new interpreter, is in :mod:`.zygote`."""

from __future__ import annotations

import atexit
import json
import os
import select
import signal
import socket
import sys
from typing import Any

from .zygote import _DEFAULTS, PRELOAD, _send

SERVER_TITLE: list[str] = []  # the server's command line (its title between forks)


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
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except Exception:  # the child imports it again and reports what is wrong
            pass
    SERVER_TITLE[:] = [sys.executable, "-m", "sim_bridge.sitl.zygote_server", str(fd)]
    _title(" ".join(SERVER_TITLE))  # (setproctitle claims the memory of argv and environ once, here)
    gc.collect()
    gc.freeze()
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)  # a handler, so SIGCHLD writes to the wake-up pipe
    _send(sock, {"ready": os.getpid()})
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


if __name__ == "__main__":
    serve(int(sys.argv[1]))
