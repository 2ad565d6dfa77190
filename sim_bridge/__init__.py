"""vtol-sitl's simulation side, by job: ``plant`` (dynamics, barometer, sensor faults), ``sim`` (the ``vtol-sim``
process), ``batch`` (in-process closed loop, step metrics, ``vtol-paper``), ``sitl`` (``vtol-sitl``, instance
claims, the pytest plugin) and ``tools`` (``vtol-bench``, the UDP fault proxy)."""

import autopilot  # noqa: F401  (the compiled-or-source choice, autopilot.native, before a sim_bridge module loads)
