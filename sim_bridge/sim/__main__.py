import sys

from autopilot.wire.lifetime import die_with_parent
from autopilot.wire.profiling import run_main

from .cli import main

die_with_parent()
sys.exit(run_main(main, "sim"))
