import sys

from autopilot.shell.cli import main
from autopilot.wire.profiling import run_main

sys.exit(run_main(main, "autopilot"))
