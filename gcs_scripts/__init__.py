"""Ground-station tools over MAVLink only (pymavlink, numpy, matplotlib): ``vtol-gcs <command>``."""

import os
import time

# When the tools started, before pymavlink's slow import: a command's --timeout counts from here.
STARTED_MONOTONIC = time.monotonic()

# MAVLink 2 framing for every link pymavlink opens here; read by pymavlink when it is first imported.
os.environ.setdefault("MAVLINK20", "1")
