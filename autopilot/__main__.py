import sys

from autopilot.shell.cli import main
from autopilot.wire.lifetime import die_with_parent
from autopilot.wire.profiling import run_main

die_with_parent()
sys.exit(run_main(main, "autopilot"))
