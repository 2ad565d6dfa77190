"""The failsafes of the flight core (DESIGN.md section 5; the shell shows them as HEARTBEAT ``system_status``
CRITICAL): the barometer lost in flight, the battery low, the ground station's heartbeats lost.

A part: it owns the active failsafe bits, takes the vehicle's situation as arguments (armed, the flight state, the
estimate) and returns what the vehicle must do (:class:`FailsafeAction`); the core carries it out. The estimator's
divergence check is the estimation part's (it must reset the filter at once); it shows here as the EKF bit.

- Barometer (no fresh sample in flight and no other height source healthy): dead-reckon on the model and descend
  at LAND_SPEED in LAND, then cut (:mod:`.landed`); LOITER, BRAKE, RTL and AUTO are refused until it is back.
- Battery (ArduCopter's ``BATT_FS_LOW_ACT``): 0 report only, 1 land, 2 RTL, judged while armed (as AP_BattMonitor
  does). On the ground an armed vehicle is disarmed instead, as ArduCopter does when it is landed. STATUSTEXT
  "Battery low: ..." on entry; arming stays refused.
- Ground station (``FS_GCS_ENABLE``, timed by the shell on wall time): the mode of :data:`GCS_FS_MODES`; on the
  ground a disarm; already landing, the landing goes on (ArduCopter's FS_OPTIONS "continue if landing").
- Radio (``FS_THR_ENABLE``): the pilot's stick stream stopped for RC_OVERRIDE_TIME (timed by the shell on wall
  time, only once a stick was heard): the mode of :data:`THR_FS_MODES` in the modes the stick flies
  (:data:`STICK_FS_MODES`); GUIDED, AUTO and RTL go on (ArduCopter's FS_OPTIONS "continue in auto" and "continue
  in guided" as always set: they need no stick), a landing goes on, on the ground a disarm.
- EKF (the IMU failed in flight, :mod:`.imu_estimation`): ArduCopter's ``FS_EKF_ACTION`` default, land.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .estimator import Estimate
from .events import Events
from .records import FS_BARO, FS_BATT, FS_EKF, FS_GCS, FS_RADIO, Failsafe, FlightState, Mode, Severity

# FS_GCS_ENABLE (ArduCopter's values) -> the mode the GCS failsafe flies. 1 RTL, 5 Land, 7 Brake (or Land) as
# ArduCopter; the others as ArduCopter falls back without the feature they need: 2 (removed in ArduCopter 4.0,
# converted to 1) and 6 (Auto DO_LAND_START, no mission) -> RTL; 3 SmartRTL or RTL -> RTL and 4 SmartRTL or Land
# -> Land (no SmartRTL here).
GCS_FS_MODES = {1: Mode.RTL, 2: Mode.RTL, 3: Mode.RTL, 4: Mode.LAND, 5: Mode.LAND, 6: Mode.RTL, 7: Mode.BRAKE}
# FS_THR_ENABLE (ArduCopter's values) -> the mode the radio failsafe flies: 1 RTL, 3 Land, 7 Brake (or Land) as
# ArduCopter; without the features they need, 2 (removed in ArduCopter 4.0, converted to 1), 4 SmartRTL or RTL and
# 6 Auto DO_LAND_START or RTL -> RTL, 5 SmartRTL or Land -> Land.
THR_FS_MODES = {1: Mode.RTL, 2: Mode.RTL, 3: Mode.LAND, 4: Mode.RTL, 5: Mode.LAND, 6: Mode.RTL, 7: Mode.BRAKE}
STICK_FS_MODES = (Mode.ALT_HOLD, Mode.LOITER, Mode.BRAKE)  # the radio failsafe acts here; elsewhere the flight goes on
BATT_FS_MODES = {1: Mode.LAND, 2: Mode.RTL}  # BATT_FS_LOW_ACT -> the mode flown (any other non-zero value: LAND)


class FailsafeAction(NamedTuple):
    """What a failsafe asks of the vehicle: a mode to change to (None: keep it), a disarm."""

    mode: Mode | None = None
    disarm: bool = False


NONE = FailsafeAction()
DISARM = FailsafeAction(disarm=True)


class Failsafes:
    """The active failsafes as bits (:attr:`bits`, the :class:`~autopilot.core.records.Failsafe` values as a plain
    int) and :attr:`dead_reckoning_alt_m`, published for the core's tick."""

    def __init__(self, events: Events) -> None:
        self._events = events
        self.bits = 0
        # The altitude the barometer was lost at while it is lost (the landing's dead-reckoning margin), else NaN.
        self.dead_reckoning_alt_m = math.nan

    def flags(self, ekf_diverged: bool) -> Failsafe:
        return Failsafe(self.bits | (FS_EKF if ekf_diverged else 0))

    # -- barometer ---------------------------------------------------------------------------------------
    def baro_lost(self, est: Estimate, state: FlightState) -> bool:
        """No fresh barometer in flight (and nothing else to hold the height on): True when the vehicle must be
        brought down in LAND (it is not landing yet)."""
        self.bits |= FS_BARO
        self.dead_reckoning_alt_m = max(est.alt_m, 0.0)
        self._events.add(Severity.CRITICAL, "Baro lost: dead-reckoning descent")
        return state != FlightState.LANDING

    def baro_recovered(self) -> None:
        self.bits &= ~FS_BARO
        self.dead_reckoning_alt_m = math.nan

    # -- battery -----------------------------------------------------------------------------------------
    def battery_low(self, reason: str, action: int, armed: bool, state: FlightState) -> FailsafeAction:
        """The battery monitor found the pack low (``reason``); ``action``: BATT_FS_LOW_ACT."""
        self.bits |= FS_BATT
        if not armed or state == FlightState.ON_GROUND:
            self._events.add(Severity.CRITICAL, f"Battery low: {reason}")
            return DISARM if armed and action else NONE
        if action == 0:
            self._events.add(Severity.CRITICAL, f"Battery low: {reason}")
            return NONE
        mode = BATT_FS_MODES.get(action, Mode.LAND)
        self._events.add(Severity.CRITICAL, f"Battery low: {reason}: {mode.name}")
        return FailsafeAction(mode)

    # -- ground station ------------------------------------------------------------------------------------
    def gcs_lost(self, action: int, armed: bool, state: FlightState) -> FailsafeAction:
        """GCS heartbeat loss; ``action``: FS_GCS_ENABLE (the mode each flies: :data:`GCS_FS_MODES`; 0 off)."""
        mode = GCS_FS_MODES.get(action)
        if self.bits & FS_GCS or mode is None:
            return NONE
        self.bits |= FS_GCS
        if not (armed and state != FlightState.ON_GROUND):
            self._events.add(Severity.CRITICAL, "GCS lost" + (": disarming" if armed else ""))
            return DISARM if armed else NONE
        if state == FlightState.LANDING:
            # Already coming down (LAND, RTL's descent, the baro failsafe): keep landing.
            self._events.add(Severity.CRITICAL, "GCS lost: continuing landing")
            return NONE
        self._events.add(Severity.CRITICAL, f"GCS lost: {mode.name}")
        return FailsafeAction(mode)

    def gcs_regained(self) -> None:
        self._clear(FS_GCS, "GCS regained")

    def _clear(self, bit: int, text: str) -> None:
        """A failsafe's cause is gone: its bit clears, once, with its text (the mode stays)."""
        if self.bits & bit:
            self.bits &= ~bit
            self._events.add(Severity.NOTICE, text)

    # -- radio (the pilot's stick) -------------------------------------------------------------------------
    def radio_lost(self, action: int, armed: bool, state: FlightState, mode: Mode) -> FailsafeAction:
        """The stick stream stopped; ``action``: FS_THR_ENABLE (:data:`THR_FS_MODES`; 0 off)."""
        fly = THR_FS_MODES.get(action)
        if self.bits & FS_RADIO or fly is None:
            return NONE
        self.bits |= FS_RADIO
        if not armed or state == FlightState.ON_GROUND:
            self._events.add(Severity.CRITICAL, "Radio Failsafe" + (" - Disarming" if armed else ""))
            return DISARM if armed else NONE
        if state == FlightState.LANDING or mode not in STICK_FS_MODES:
            going_on = "Landing" if state == FlightState.LANDING else f"{mode.name} Mode"
            self._events.add(Severity.CRITICAL, f"Radio Failsafe - Continuing {going_on}")
            return NONE
        self._events.add(Severity.CRITICAL, f"Radio Failsafe: {fly.name}")
        return FailsafeAction(fly)

    def radio_regained(self) -> None:
        self._clear(FS_RADIO, "Radio Failsafe Cleared")

    def prearm_failures(self) -> list[str]:
        return ["battery low"] if self.bits & FS_BATT else []

    # -- the EKF (the IMU failed in flight: see .imu_estimation) -------------------------------------------
    def ekf_failsafe(self, armed: bool, state: FlightState) -> FailsafeAction:
        """ArduCopter's EKF failsafe at FS_EKF_ACTION's default: land; landed, disarm; already landing, go on. The
        bit itself is the estimation part's (the flags' ``ekf_diverged``)."""
        if not armed:
            return NONE
        if state == FlightState.ON_GROUND:
            return DISARM
        return NONE if state == FlightState.LANDING else FailsafeAction(Mode.LAND)
