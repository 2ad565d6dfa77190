import sys

from sim_bridge.sim.cli import main

sys.exit(main())
