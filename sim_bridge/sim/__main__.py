import sys

from autopilot.wire.profiling import run_main

from .cli import main

sys.exit(run_main(main, "sim"))
