"""``vtol-gcs takeoff``: arm, take off to ``--alt`` metres above home and wait until the altitude is held.

Switches to GUIDED if needed, waits for the vehicle's pre-arm checks, arms, sends NAV_TAKEOFF and succeeds once
the altitude stays within ``--tol`` of the target for ``--hold`` seconds of vehicle time.
"""

from __future__ import annotations

import sys

from .. import cli_support, procedures
from .altitude_hold import AltitudeHold

NAME = "takeoff"
HELP = "arm, take off to --alt metres and wait until the altitude is held"
COMMAND = AltitudeHold(
    procedures.takeoff_and_hold,
    "takeoff  ",
    "target altitude above home, m (default 10)",
    10.0,
    "took off to {alt:g} m: ",
    "the takeoff command",
)
add_arguments, run = COMMAND.add_arguments, COMMAND.run


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
