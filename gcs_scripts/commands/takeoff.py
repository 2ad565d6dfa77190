"""``vtol-gcs takeoff``: arm, take off to ``--alt`` metres above home and wait until the altitude is held.

Switches to GUIDED if needed, waits for the vehicle's pre-arm checks, arms, sends NAV_TAKEOFF and succeeds once
the altitude stays within ``--tol`` of the target for ``--hold`` seconds of vehicle time.
"""

from __future__ import annotations

import sys

from .. import cli_support, procedures
from ..cli_support import Context, Result, fmt
from ..status import StatusTracker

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
    c = ctx.vehicle()
    tracker = StatusTracker(c)
    data = procedures.takeoff_and_hold(
        c,
        a.alt,
        a.tol,
        max(a.hold, 0.0),
        truth=a.truth,
        on_message=lambda _m: ctx.progress.show(tracker.line("takeoff  ")),
    )
    ctx.progress.done()
    text = (
        f"took off to {a.alt:g} m: held {fmt(data['alt_m'], '.2f', 'm')} (±{a.tol:g} m for {a.hold:g} s) "
        f"{fmt(data['reached_after_s'], '.1f', 's')} after the takeoff command (vehicle time)"
    )
    return Result(data, text)


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
