"""A child started with parent_env() ends with its parent (autopilot/wire/lifetime.py), and the request is the child's
own: the launcher starts its processes without a preexec_fn, so no Python runs between fork and exec."""

from __future__ import annotations

import inspect
import os
import select
import signal
import subprocess
import sys

import pytest

from sim_bridge.sitl import launcher

pytestmark = pytest.mark.unit

# The middle process starts the child (with or without parent_env), prints its pid and waits on stdin; the child
# asks to die with the middle one, prints whether VTOL_PARENT_PID is left for its own children, then sleeps.
CHILD = (
    "import os, sys, time; from autopilot.wire.lifetime import PARENT_ENV, die_with_parent; die_with_parent(); "
    "print(PARENT_ENV in os.environ, flush=True); time.sleep(60)"
)
MIDDLE = (
    "import subprocess, sys; from autopilot.wire.lifetime import parent_env; w = int(sys.argv[1]); "
    "p = subprocess.Popen([sys.executable, '-c', sys.argv[2]], pass_fds=(w,), stdout=w, "
    "env=parent_env() if sys.argv[3] == '1' else None); print(p.pid, flush=True); sys.stdin.read()"
)


def _child_ends_with_middle(bound: bool, wait_s: float) -> tuple[bool, str]:
    """(whether the child's end of the pipe closed within ``wait_s`` of the middle process's SIGKILL, the child's
    line)."""
    r, w = os.pipe()
    middle = subprocess.Popen(
        [sys.executable, "-c", MIDDLE, str(w), CHILD, "1" if bound else "0"],
        pass_fds=(w,),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    os.close(w)
    child_pid = int(middle.stdout.readline())
    try:
        line = b""
        while not line.endswith(b"\n"):  # the child is past die_with_parent()
            assert select.select([r], [], [], 30)[0], "the child never started"
            line += os.read(r, 100)
        middle.kill()
        middle.wait(10)
        ended = bool(select.select([r], [], [], wait_s)[0]) and os.read(r, 100) == b""  # EOF: the child has exited
        return ended, line.decode().strip()
    finally:
        os.close(r)
        try:
            os.kill(child_pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        middle.stdin.close()


def test_a_child_started_with_parent_env_ends_with_its_parent():
    ended, line = _child_ends_with_middle(True, 10.0)
    assert ended and line == "False"  # ... and its own children would not be bound to its parent


def test_without_parent_env_the_child_outlives_its_parent():
    ended, line = _child_ends_with_middle(False, 1.0)  # (the other test's exit takes milliseconds)
    assert not ended and line == "False"


def test_the_launcher_runs_no_python_between_fork_and_exec():
    # (its fork server runs Python after fork, but in a process of its own that has no other thread: zygote.py)
    source = inspect.getsource(launcher.Instance._spawn)
    assert "preexec_fn" not in source and "parent_env()" in source
