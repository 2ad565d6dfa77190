"""Fault-injection UDP proxy for tests: drop, duplicate, reorder, delay and corrupt datagrams.

It sits between two of our processes (autopilot ⇄ sim on the sim link, autopilot ⇄ ground station on
a GCS link) so tests can check lockstep resends, duplicate handling, link-loss failsafes and MAVLink
CRC rejection against a real transport, without either peer knowing it is there.

Topology::

    peer A ──▶ listen socket ──(faults a_to_b)──▶ relay socket ──▶ target (peer B)
    peer A ◀── listen socket ◀──(faults b_to_a)── relay socket ◀── peer B

Peer A sends to the listen address; the proxy forwards from its own relay socket to the fixed target;
whatever arrives on the relay socket is forwarded to A's most recent source address (the same
"reply to the latest sender" rule our sim link uses, so a restarted peer is picked up).

Modules: ``pipeline`` (:class:`Faults` and the pure per-direction fault logic), ``proxy`` (:class:`FaultProxy`,
the sockets and the thread), ``cli`` (the command line).

All randomness comes from numpy Generators seeded from ``seed`` (one stream per direction, so the
fault pattern of one direction does not depend on how traffic of the other interleaves with it):
the same datagram sequence under the same faults gives the same result.

CLI::

    python -m sim_bridge.tools.fault_proxy --listen 127.0.0.1:14600 --target 127.0.0.1:14550 \\
        --drop 10 --dup 5 --reorder 5 --delay-ms 20 --corrupt 1 --seed 3
"""

from .pipeline import COUNTER_NAMES, DIRECTION_CHOICES, DIRECTIONS, Faults
from .proxy import FaultProxy

__all__ = ["COUNTER_NAMES", "DIRECTIONS", "DIRECTION_CHOICES", "FaultProxy", "Faults"]
