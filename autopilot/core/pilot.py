"""The pilot's throttle stick: the part that keeps the last stick the shell heard and turns it into the climb rate
ALT_HOLD and LOITER fly (ArduCopter's ``Copter::get_pilot_desired_climb_rate``, ``ArduCopter/Attitude.cpp``).

The stick is ArduCopter's throttle ``control_in``: 0 … 1000, mid stick 500. The shell decodes MANUAL_CONTROL and
RC_CHANNELS_OVERRIDE into it once (:mod:`autopilot.shell.sticks`) and times the stream's loss on wall time; the core
keeps the value and the vehicle time it arrived, and reads no clock; a stream lost is a release, with the radio
failsafe's action (:mod:`.failsafes`).

    below the dead zone:  rate = PILOT_SPEED_DN · (stick − (500 − THR_DZ)) / (500 − THR_DZ)      (negative)
    above the dead zone:  rate = PILOT_SPEED_UP · (stick − (500 + THR_DZ)) / (1000 − (500 + THR_DZ))
    inside:               0

PILOT_SPEED_DN 0 means PILOT_SPEED_UP (ArduCopter's ``get_pilot_speed_dn``). With no stick heard, released, or the
radio failsafe on, the rate is 0: the mode holds (ArduCopter returns 0 then too).
"""

from __future__ import annotations

import math

from .hotpath import clamp
from .params import ParamSet

MID_STICK = 500.0  # ArduCopter's get_throttle_mid() without toy mode
STICK_MAX = 1000.0


def speed_dn_cms(p: ParamSet) -> float:
    """PILOT_SPEED_DN, or PILOT_SPEED_UP when it is 0 (ArduCopter's ``get_pilot_speed_dn``)."""
    return p["PILOT_SPEED_DN"] or p["PILOT_SPEED_UP"]


def desired_climb_rate_cms(stick: float, p: ParamSet) -> float:
    """The climb rate (cm/s, up positive) the throttle ``stick`` (0 … 1000) asks for."""
    stick = clamp(stick, 0.0, STICK_MAX)
    dead_zone = clamp(p["THR_DZ"], 0.0, 400.0)
    top, bottom = MID_STICK + dead_zone, MID_STICK - dead_zone
    if stick < bottom:
        return speed_dn_cms(p) * (stick - bottom) / bottom
    if stick > top:
        return p["PILOT_SPEED_UP"] * (stick - top) / (STICK_MAX - top)
    return 0.0


class PilotStick:
    """The last throttle stick heard (:attr:`stick`, NaN: none or released) and when (:attr:`heard_s`, vehicle
    time; NaN before the first). :attr:`active` says a stick is in use: the modes fly it."""

    def __init__(self) -> None:
        self.stick = math.nan
        self.heard_s = math.nan
        self.active = False

    def hear(self, stick: float | None, time_s: float) -> None:
        """A stick from the ground station in control (None: the override released)."""
        self.heard_s = float(time_s)
        if stick is None or not math.isfinite(stick):
            self.stick, self.active = math.nan, False
        else:
            self.stick, self.active = float(stick), True

    def climb_rate_mps(self, p: ParamSet) -> float:
        """The climb rate (m/s) the stick asks for now; 0 with no stick (released, or its stream lost)."""
        if not self.active:
            return 0.0
        return desired_climb_rate_cms(self.stick, p) / 100.0

    def too_high(self, p: ParamSet) -> bool:
        """The stick asks for a climb: arming is refused (ArduCopter's "Throttle too high")."""
        return self.active and desired_climb_rate_cms(self.stick, p) > 0.0
