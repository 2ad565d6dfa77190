"""The ``vtol-sim`` process (DESIGN.md section 3): ``config`` (its typed, self-validating configuration),
``process`` (the :class:`~sim_bridge.sim.process.Sim`: lockstep and realtime loops), ``cli`` (options, start-up
and exit lines). Runs as ``vtol-sim`` or ``python -m sim_bridge.sim``."""

import os

# Set before anything of the process imports numpy. One draw a tick: BLAS threads only cost (see autopilot cli).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
