"""The garbage collector and the loops: what a process built before its loop is set aside, once.

CPython's cyclic collector walks every tracked container of a generation it collects; the oldest generation holds
everything imported (pymavlink's dialect alone is tens of thousands of objects). A full collection in the middle of a
lockstep tick stalls it for milliseconds, and in lockstep the peer waits just as long. ``gc.freeze()`` moves what
exists into a permanent generation the collector no longer walks (CPython's documented use: after start-up, before
the work); the loops' own garbage is still collected as before.
"""

from __future__ import annotations

import gc


def freeze_startup() -> None:
    """Collect the start-up's garbage, then freeze the rest: call once, just before a loop starts."""
    gc.collect()
    gc.freeze()
