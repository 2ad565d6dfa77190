"""A process started by ``vtol-sitl`` or the pytest plugin ends with its starter (Linux's ``PR_SET_PDEATHSIG``).

The starter names itself in ``VTOL_PARENT_PID``; the child, first thing at start-up, asks the kernel for SIGTERM when
that parent goes, then checks the parent is still the one named (it may have died before the request). The child
asks, not the starter in a ``preexec_fn``: a ``preexec_fn`` runs Python in the forked child of a process that may have
other threads (a test with MAVSDK's gRPC running) and makes ``subprocess`` run the interpreter's fork hooks, which can
crash or deadlock it; without one, ``subprocess`` forks and execs without running Python in between.
"""

from __future__ import annotations

import os
import signal

PARENT_ENV = "VTOL_PARENT_PID"
PR_SET_PDEATHSIG = 1


def parent_env() -> dict[str, str]:
    """The environment for a child that is to end with this process."""
    return {**os.environ, PARENT_ENV: str(os.getpid())}


def die_with_parent() -> None:
    """If started with :func:`parent_env`: SIGTERM when the parent dies (elsewhere than Linux: nothing). The variable
    is taken out, so this process's own children are not bound to its parent."""
    pid = os.environ.pop(PARENT_ENV, "")
    if not pid.isdigit():
        return
    try:
        import ctypes

        if ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM) != 0:
            return
    except (OSError, AttributeError):
        return
    if os.getppid() != int(pid):  # the parent was gone before the request: no signal would come
        os.kill(os.getpid(), signal.SIGTERM)
