"""``cProfile`` around a process's ``main`` when ``VTOL_PROFILE_DIR`` names a folder (``vtol-bench --profile``).

Each process writes ``<name>-<pid>.prof`` there when it exits (a clean exit, SIGTERM included): read it with
``python -m pstats`` or snakeviz. Without the variable ``main`` runs as it is, at no cost."""

from __future__ import annotations

import os
from collections.abc import Callable

PROFILE_ENV = "VTOL_PROFILE_DIR"


def run_main(main: Callable[[], int], name: str) -> int:
    folder = os.environ.get(PROFILE_ENV)
    if not folder:
        return main()
    import cProfile

    profile = cProfile.Profile()
    try:
        return profile.runcall(main)
    finally:
        os.makedirs(folder, exist_ok=True)
        profile.dump_stats(os.path.join(folder, f"{name}-{os.getpid()}.prof"))
