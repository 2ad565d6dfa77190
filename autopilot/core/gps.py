"""The GPS receiver's state as the vehicle knows it: the last report, its fix type, and the loss timeout.

The core does not fuse GPS altitude (control stays on the barometer); the receiver's state feeds the status
record (SYS_STATUS' GPS bits, GPS_RAW_INT), the ``ARMING_GPS`` pre-arm check and the STATUSTEXTs on a change.
A receiver silent for ``GPS_TIMEOUT_S`` of vehicle time is lost, as ArduPilot's AP_GPS treats one (its
``GPS_TIMEOUT_MS``, 4 s): the fix type falls to 0 until it reports again. Nothing here reads a clock.
"""

from __future__ import annotations

import math

from .records import GpsFix, Severity

GPS_TIMEOUT_S = 4.0
FIX_3D = 3  # GPS_FIX_TYPE_3D_FIX: what the vehicle calls a good fix (ArduCopter's GPS health needs 3D)


class GpsMonitor:
    """``add(fix, time_s)`` for each report; ``timeout()`` once vehicle time passes ``deadline_s``. Both return
    the event to report, or None."""

    def __init__(self) -> None:
        self.last: GpsFix | None = None
        self.fix_type = 0  # 0: no receiver heard, or it went silent; else the last report's fix type
        self.deadline_s = math.inf  # vehicle time at which the receiver counts as lost

    @property
    def healthy(self) -> bool:
        return self.fix_type >= FIX_3D

    def add(self, fix: GpsFix, time_s: float) -> tuple[Severity, str] | None:
        self.last = fix
        self.deadline_s = time_s + GPS_TIMEOUT_S
        return self._set(fix.fix_type, fix.satellites)

    def timeout(self) -> tuple[Severity, str] | None:
        self.deadline_s = math.inf
        was = self.fix_type
        self.fix_type = 0
        return (Severity.WARNING, f"GPS lost: no data for {GPS_TIMEOUT_S:g} s") if was else None

    def _set(self, fix_type: int, satellites: int) -> tuple[Severity, str] | None:
        was = self.fix_type
        self.fix_type = fix_type
        if fix_type >= FIX_3D > was:
            return Severity.INFO, f"GPS: 3D fix, {satellites} satellites"
        if was >= FIX_3D > fix_type:
            return Severity.WARNING, "GPS: fix lost (no 3D fix)"
        return None
