"""``python -m gcs_scripts <command>``: the same as ``vtol-gcs <command>``."""

import sys

from .cli import main

sys.exit(main())
