"""The pure flight core: no clocks, no I/O, no globals. Time arrives as ``dt_s`` or timestamps.

Some of its modules may run compiled (:mod:`autopilot.native`): their sources are loaded instead when they changed
since (:data:`COMPILED_MODULES`: the modules that run compiled).
"""

from pathlib import Path

from autopilot.native import use_sources_if_stale

COMPILED_MODULES = use_sources_if_stale(__name__, Path(__file__).parent)  # the ones that run compiled, if any
