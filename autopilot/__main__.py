import sys

from autopilot.shell.cli import main

sys.exit(main())
