"""The pure flight core: no clocks, no I/O, no globals. Time arrives as ``dt_s`` or timestamps.

Most of its modules may run compiled (:mod:`autopilot.native`; the choice is made when ``autopilot`` is imported):
:data:`COMPILED_MODULES` are the modules that run compiled, the core's and the per-tick path's (``package.module``).
"""

from autopilot.native import use_sources_if_any_stale

COMPILED_MODULES = use_sources_if_any_stale()  # the ones that run compiled, if any (the choice already made)
