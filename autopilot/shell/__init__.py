"""The autopilot shell: MAVLink links, clock, scheduler, telemetry, logging around the pure core."""
