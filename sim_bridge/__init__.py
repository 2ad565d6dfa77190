"""vtol-sitl plant simulator: vertical dynamics, barometer, the lockstep MAVLink link and launchers."""
