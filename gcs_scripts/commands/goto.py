"""``vtol-gcs goto --alt ALT``: change the altitude target in flight and wait until the new altitude is held."""

from __future__ import annotations

import sys

from .. import cli_support, procedures
from .altitude_hold import AltitudeHold

NAME = "goto"
HELP = "change altitude to --alt metres above home (in the air, GUIDED) and wait until it is held"
COMMAND = AltitudeHold(
    procedures.goto_and_hold, "goto  ", "new altitude above home, m", None, "at {alt:g} m: ", "the command"
)
add_arguments, run = COMMAND.add_arguments, COMMAND.run


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
