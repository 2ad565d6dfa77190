"""The pure flight core: no clocks, no I/O, no globals. Time arrives as ``dt_s`` or timestamps.

Most of its modules may run compiled: ``autopilot`` (the package) chooses, before any of them is imported
(:mod:`autopilot.native`; ``autopilot.COMPILED_MODULES``: the modules that run compiled).
"""
