"""Ground-station tools over MAVLink only (pymavlink, numpy, matplotlib): ``vtol-gcs <command>``."""

import time

# When the tools started, before pymavlink's slow import: a command's --timeout counts from here.
STARTED_MONOTONIC = time.monotonic()
