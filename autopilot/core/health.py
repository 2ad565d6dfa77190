"""The GPS receiver's and the battery's reports in the flight core: their monitors, the STATUSTEXTs on a change,
the ``ARMING_GPS`` pre-arm check (arming needs a 3D fix).

A part: the core calls :meth:`SensorHealth.reports` only on a tick with a report or past the GPS timeout
(:attr:`SensorHealth.gps_deadline_s`), so a vehicle without a GPS or a battery pays one comparison per tick. It
returns the reason the pack just became low, for the failsafes (:mod:`.failsafes`) to act on.
"""

from __future__ import annotations

from .battery import BatteryMonitor
from .events import Events
from .gps import GpsMonitor
from .params import ParamSet
from .records import BatteryState, CoreInputs, GpsFix


class SensorHealth:
    def __init__(self, events: Events, params: ParamSet) -> None:
        self._events = events
        self._params = params
        self._gps = GpsMonitor()
        self._battery = BatteryMonitor()
        # Published for the core's tick and status (changed only by reports()):
        self.gps_deadline_s = self._gps.deadline_s  # vehicle time the receiver counts as lost (inf: not heard)
        self.gps_last: GpsFix | None = None  # the last GPS report
        self.gps_fix_type = 0  # GPS_FIX_TYPE now (0: not heard, or timed out)
        self.gps_healthy = False  # a 3D fix within the timeout
        self.battery_state: BatteryState | None = None  # the last battery report and what was worked out of it

    def reports(self, inp: CoreInputs, armed: bool) -> str | None:
        """This tick's GPS and battery reports (or the GPS timeout): the reason the pack just became low, else None."""
        gps, battery, gps_monitor = inp.gps, inp.battery, self._gps
        if gps is not None:
            event = gps_monitor.add(gps, inp.time_s)
        elif inp.time_s > gps_monitor.deadline_s:
            event = gps_monitor.timeout()
        else:
            event = None
        self.gps_deadline_s, self.gps_last = gps_monitor.deadline_s, gps_monitor.last
        self.gps_fix_type, self.gps_healthy = gps_monitor.fix_type, gps_monitor.healthy
        if event is not None:
            self._events.add(*event)
        if battery is None:
            return None
        p = self._params
        low = self._battery.add(battery, inp.time_s, p["BATT_CAPACITY"], p["BATT_LOW_MAH"], p["BATT_LOW_VOLT"],
                                p["BATT_LOW_TIMER"], armed)  # fmt: skip
        self.battery_state = self._battery.state
        return low

    def prearm_failures(self) -> list[str]:
        return ["GPS: need 3D fix"] if self._params["ARMING_GPS"] and not self._gps.healthy else []
