"""Real SITL vehicles as processes: ``launcher`` (``vtol-sitl``: a sim and an autopilot per instance),
``instances`` (the port plan and the per-instance claims), ``pytest_plugin`` (the ``sitl`` fixture)."""
