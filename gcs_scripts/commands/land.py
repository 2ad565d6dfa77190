"""``vtol-gcs land``: land (NAV_LAND) and wait until the vehicle is on the ground and disarmed."""

from __future__ import annotations

import sys

from .. import cli_support, procedures
from ..cli_support import Context, Result, fmt

NAME = "land"
HELP = "land and wait until the vehicle is on the ground and disarmed"


def add_arguments(ap) -> None:
    cli_support.add_vehicle_options(ap, timeout_s=180.0)
    cli_support.add_json_option(ap)


def run(ctx: Context) -> Result:
    data = cli_support.fly(ctx, procedures.land_and_wait, "land  ")
    if data["already_landed"]:
        return Result(data, "already on the ground and disarmed")
    return Result(
        data, f"landed and disarmed {fmt(data['landed_after_s'], '.1f', 's')} after the land command (vehicle time)"
    )


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
