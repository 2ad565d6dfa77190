"""vtol-sitl autopilot: a pure flight core (``autopilot.core``) and a MAVLink shell (``autopilot.shell``).

Importing it chooses, once, whether the compiled modules run or their sources (:mod:`autopilot.native`), before
any of them is imported."""

from autopilot.native import use_sources_if_any_stale

__version__ = "0.1.0"
COMPILED_MODULES = use_sources_if_any_stale()  # the modules that run compiled (package.module), if any
