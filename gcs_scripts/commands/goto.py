"""``vtol-gcs goto --alt ALT``: change the altitude target in flight and wait until the new altitude is held."""

from __future__ import annotations

import sys

from .. import cli_support, procedures
from ..cli_support import Context, Result

NAME = "goto"
HELP = "change altitude to --alt metres above home (in the air, GUIDED) and wait until it is held"


def add_arguments(ap) -> None:
    ap.add_argument("--alt", type=cli_support.finite_float, required=True, help="new altitude above home, m")
    cli_support.add_hold_options(ap)
    cli_support.add_vehicle_options(ap, timeout_s=120.0)
    cli_support.add_json_option(ap)


def run(ctx: Context) -> Result:
    a = ctx.args
    data = cli_support.fly(ctx, procedures.goto_and_hold, "goto  ", a.alt, a.tol, max(a.hold, 0.0), truth=a.truth)
    return Result(data, f"at {a.alt:g} m: " + cli_support.held_text(a, data, "the command"))


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
