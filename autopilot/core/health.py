"""The GPS receiver's and the battery's reports in the flight core: events, pre-arm checks, the battery failsafe;
and the ground-station link's failsafe (timed by the shell).

A part of :class:`~autopilot.core.flight.FlightCore` (its mixin, like :mod:`.modes`); the attributes it uses are
the core's, declared here for the type checker. The tick calls :meth:`SensorHealth._sensor_reports` only on a tick
with a report or past the GPS timeout, so a vehicle without a GPS or a battery pays one comparison per tick.

Battery failsafe (ArduCopter's ``BATT_FS_LOW_ACT``): 0 report only, 1 land, 2 RTL, judged while armed (as
AP_BattMonitor does). On the ground an armed vehicle is disarmed instead, as ArduCopter does when it is landed.
STATUSTEXT "Battery low: ..." on entry; the Failsafe flag makes the HEARTBEAT CRITICAL. ``ARMING_GPS`` 1: arming
needs a 3D fix.
"""

from __future__ import annotations

from collections.abc import Callable

from .battery import BatteryMonitor
from .gps import GpsMonitor
from .modes import GCS_FS_MODES
from .params import ParamSet
from .records import FS_BATT, FS_GCS, CommandResult, CoreInputs, FlightState, Mode, Severity


class SensorHealth:
    params: ParamSet
    armed: bool

    state: FlightState
    _failsafes: int
    _event: Callable[[Severity, str], None]
    _disarm: Callable[[str], None]
    set_mode: Callable[[int], CommandResult]

    def _init_health(self) -> None:
        self.gps = GpsMonitor()
        self.battery = BatteryMonitor()

    def _sensor_reports(self, inp: CoreInputs) -> None:
        gps, battery = inp.gps, inp.battery
        if gps is not None:
            event = self.gps.add(gps, inp.time_s)
        elif inp.time_s > self.gps.deadline_s:
            event = self.gps.timeout()
        else:
            event = None
        if event is not None:
            self._event(*event)
        if battery is not None:
            p = self.params
            low = self.battery.add(
                battery,
                inp.time_s,
                p["BATT_CAPACITY"],
                p["BATT_LOW_MAH"],
                p["BATT_LOW_VOLT"],
                p["BATT_LOW_TIMER"],
                self.armed,
            )
            if low is not None:
                self._battery_failsafe(low)

    def _battery_failsafe(self, reason: str) -> None:
        self._failsafes |= FS_BATT
        action = int(self.params["BATT_FS_LOW_ACT"])
        if not self.armed or self.state == FlightState.ON_GROUND:
            self._event(Severity.CRITICAL, f"Battery low: {reason}")
            if self.armed and action:
                self._disarm("Disarming motors")
        elif action == 0:
            self._event(Severity.CRITICAL, f"Battery low: {reason}")
        else:
            # 2 is RTL; until RTL mode exists on this vehicle it lands (getattr: RTL once the Mode enum has it).
            mode = getattr(Mode, "RTL", Mode.LAND) if action == 2 else Mode.LAND
            self._event(Severity.CRITICAL, f"Battery low: {reason}: {mode.name}")
            self.set_mode(mode)

    def _health_prearm(self) -> list[str]:
        reasons = []
        if self._failsafes & FS_BATT:
            reasons.append("battery low")
        if self.params["ARMING_GPS"] and not self.gps.healthy:
            reasons.append("GPS: need 3D fix")
        return reasons

    def gcs_lost(self, action: int) -> None:
        """GCS heartbeat loss (timed by the shell on wall time). action: FS_GCS_ENABLE, ArduCopter's values
        (the mode each flies: ``modes.GCS_FS_MODES``; 0 off)."""
        mode = GCS_FS_MODES.get(action)
        if self._failsafes & FS_GCS or mode is None:
            return
        self._failsafes |= FS_GCS
        if not (self.armed and self.state != FlightState.ON_GROUND):
            self._event(Severity.CRITICAL, "GCS lost" + (": disarming" if self.armed else ""))
            if self.armed:
                self._disarm("Disarming motors")
            return
        if self.state == FlightState.LANDING:
            # Already coming down (LAND, RTL's descent, the baro failsafe): keep landing, as ArduCopter does
            # with FS_OPTIONS "continue if landing".
            self._event(Severity.CRITICAL, "GCS lost: continuing landing")
            return
        self._event(Severity.CRITICAL, f"GCS lost: {mode.name}")
        self.set_mode(mode)

    def gcs_regained(self) -> None:
        if self._failsafes & FS_GCS:
            self._failsafes &= ~FS_GCS
            self._event(Severity.NOTICE, "GCS regained")
