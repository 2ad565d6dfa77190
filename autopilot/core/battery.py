"""The battery as the vehicle knows it: remaining capacity and the low-battery conditions, ArduPilot's way.

AP_BattMonitor's meanings: remaining capacity = ``BATT_CAPACITY`` − consumed (mAh), as a percentage of
``BATT_CAPACITY``; the pack is low when the remaining capacity falls below ``BATT_LOW_MAH`` (0 = off), at once, or
when the voltage has stayed below ``BATT_LOW_VOLT`` (0 = off) for ``BATT_LOW_TIMER`` seconds without a break (so a
sag under a climb does not trip it). As in AP_BattMonitor::check_failsafes the conditions are judged only while
armed, and once low the pack stays low (the failsafe does not clear, and arming stays refused). Time runs on the
reports' vehicle time; nothing here reads a clock.
"""

from __future__ import annotations

import math

from .records import BatteryReading, BatteryState

MIN_CURRENT_FOR_ESTIMATE_A = 0.5  # below this the time left is not estimated (reported unknown)


class BatteryMonitor:
    """``add(reading, time_s, ...)`` for each report: updates :attr:`state` and returns the reason the pack just
    became low (e.g. "14.0 V, 4500 mAh used"), else None."""

    def __init__(self) -> None:
        self.state: BatteryState | None = None
        self.low = False
        self._volt_low_since_s: float | None = None

    def add(
        self,
        reading: BatteryReading,
        time_s: float,
        capacity_mah: float,
        low_mah: float,
        low_volt_v: float,
        low_timer_s: float,
        armed: bool = True,
    ) -> str | None:
        remaining_mah = capacity_mah - reading.consumed_mah
        pct = min(max(100.0 * remaining_mah / capacity_mah, 0.0), 100.0) if capacity_mah > 0.0 else math.nan
        current = reading.current_a
        left = max(remaining_mah, 0.0) * 3.6 / current if current >= MIN_CURRENT_FOR_ESTIMATE_A else math.nan
        self.state = BatteryState(reading, pct, left)
        if not armed:
            self._volt_low_since_s = None
            return None
        if low_volt_v > 0.0 and reading.voltage_v < low_volt_v:
            if self._volt_low_since_s is None:
                self._volt_low_since_s = time_s
            volt_low = time_s - self._volt_low_since_s >= low_timer_s
        else:
            self._volt_low_since_s = None
            volt_low = False
        cap_low = low_mah > 0.0 and remaining_mah < low_mah
        if self.low or not (volt_low or cap_low):
            return None
        self.low = True
        return f"{reading.voltage_v:.1f} V, {reading.consumed_mah:.0f} mAh used"
