import sys

from sim_bridge.sim import main

sys.exit(main())
