"""vtol-sitl autopilot: a pure flight core (``autopilot.core``) and a MAVLink shell (``autopilot.shell``)."""

__version__ = "0.1.0"
