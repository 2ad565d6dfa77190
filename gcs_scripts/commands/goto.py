"""``vtol-gcs goto --alt ALT``: change the altitude target in flight and wait until the new altitude is held."""

from __future__ import annotations

import sys

from .. import cli_support, procedures
from ..cli_support import Context, Result, fmt
from ..status import StatusTracker

NAME = "goto"
HELP = "change altitude to --alt metres above home (in the air, GUIDED) and wait until it is held"


def add_arguments(ap) -> None:
    ap.add_argument("--alt", type=cli_support.finite_float, required=True, help="new altitude above home, m")
    cli_support.add_hold_options(ap)
    cli_support.add_vehicle_options(ap, timeout_s=120.0)
    cli_support.add_json_option(ap)


def run(ctx: Context) -> Result:
    a = ctx.args
    c = ctx.vehicle()
    tracker = StatusTracker(c)
    data = procedures.goto_and_hold(
        c,
        a.alt,
        a.tol,
        max(a.hold, 0.0),
        truth=a.truth,
        on_message=lambda _m: ctx.progress.show(tracker.line("goto  ")),
    )
    ctx.progress.done()
    text = (
        f"at {a.alt:g} m: held {fmt(data['alt_m'], '.2f', 'm')} (±{a.tol:g} m for {a.hold:g} s) "
        f"{fmt(data['reached_after_s'], '.1f', 's')} after the command (vehicle time)"
    )
    return Result(data, text)


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
