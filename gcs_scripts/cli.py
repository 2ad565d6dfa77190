"""``vtol-gcs <command>`` (also ``python -m gcs_scripts <command>``): the ground-station tools, one subcommand
per module of :mod:`gcs_scripts.commands` (each also runs as ``python -m gcs_scripts.commands.<command>``). They
speak MAVLink only: pymavlink, numpy and matplotlib, never the autopilot's or the simulator's code."""

from __future__ import annotations

import argparse
import sys

from . import cli_support
from .commands import analyze, demo, goto, inject, land, log, mission, monitor, param, plot, stick, takeoff

COMMANDS = (takeoff, land, goto, mission, param, monitor, stick, plot, analyze, demo, inject, log)


def build_parser() -> argparse.ArgumentParser:
    ap = cli_support.Parser(
        prog="vtol-gcs",
        description="vtol-sitl ground-station tools over MAVLink.",
        epilog="Exit codes: 0 success, 1 failure, 2 bad usage, 3 no vehicle, 130 interrupted.",
    )
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for mod in COMMANDS:
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_module=mod)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = cli_support.parse(build_parser(), argv)
    mod = args._module
    return cli_support.execute(mod.NAME, args, mod.run)


if __name__ == "__main__":
    sys.exit(main())
