"""``vtol-gcs takeoff``: arm, take off to ``--alt`` metres above home and wait until the altitude is held.

Switches to GUIDED if needed, waits for the vehicle's pre-arm checks, arms, sends NAV_TAKEOFF and succeeds once
the altitude stays within ``--tol`` of the target for ``--hold`` seconds of vehicle time.
"""

from __future__ import annotations

import sys

from .. import cli_support, procedures
from ..cli_support import Context, Result

NAME = "takeoff"
HELP = "arm, take off to --alt metres and wait until the altitude is held"


def add_arguments(ap) -> None:
    ap.add_argument(
        "--alt", type=cli_support.finite_float, default=10.0, help="target altitude above home, m (default 10)"
    )
    cli_support.add_hold_options(ap)
    cli_support.add_vehicle_options(ap, timeout_s=120.0)
    cli_support.add_json_option(ap)


def run(ctx: Context) -> Result:
    a = ctx.args
    data = cli_support.fly(ctx, procedures.takeoff_and_hold, "takeoff  ", a.alt, a.tol, max(a.hold, 0.0), truth=a.truth)
    return Result(data, f"took off to {a.alt:g} m: " + cli_support.held_text(a, data, "the takeoff command"))


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
