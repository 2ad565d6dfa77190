"""The MAVLink wire and the numbers both processes share: bytes in, bytes out, no sockets, no threads.

``dialect`` (pymavlink's MAVLink 2 dialect, message ids and CRC_EXTRA), ``framing`` (the one CRC, MAVLink 2
frames, renumbering, signing, PROTOCOL_VERSION), ``simlink`` (the sim link's frame format, both ends),
``signing`` (signing keys applied to pymavlink codecs), ``units`` (MAVLink's integer units and NED),
``instance`` (ports, sysids, the rate rule, home), ``spin`` (the lockstep ends' busy-wait), ``param_file`` (the
instance's parameter file: name, format, document), ``dataflash`` (ArduPilot's DataFlash ``.bin`` log, written).

The autopilot's shell and ``sim_bridge`` both import this package; it imports pymavlink, fastcrc and the
standard library, and from the project only ``autopilot.core.errors`` (the ConfigError of the rate rule).
"""
