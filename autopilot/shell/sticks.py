"""The pilot's sticks from the ground station: MANUAL_CONTROL and RC_CHANNELS_OVERRIDE decoded once into the
throttle stick the core flies (:mod:`autopilot.core.pilot`), and the loss of their stream timed (RC_OVERRIDE_TIME).

As ArduPilot's ``GCS_MAVLINK::handle_manual_control`` / ``handle_rc_channels_override``:

- only from the ground station in control (the sender's system id is SYSID_MYGCS);
- MANUAL_CONTROL only when its ``target`` is our system id; ``z`` 0 … 1000 is the throttle (Copter's
  ``manual_override(channel_throttle, z, 0, 1000)``), INT16_MAX releases it, a negative ``z`` is ignored ("Copter
  doesn't do negative thrust");
- RC_CHANNELS_OVERRIDE (addressed to us or broadcast: the inbound router checks its targets): ``chan3_raw`` is the
  throttle in PWM µs, 0 releases it, UINT16_MAX leaves it as it is. PWM maps to the stick over 1000 … 2000 µs
  (ArduPilot SITL's RC3_MIN / RC3_MAX), so MANUAL_CONTROL's z and ``1000 + z`` µs are the same stick.

The stream's loss is timed on **wall** time (DESIGN.md section 4: a timer about an external peer), so a lockstep
vehicle running many times faster than real time does not trip it between a client's messages; the core gets
the vehicle time each stick arrived. It applies only once a stick was heard, and not after a release (the pilot let
go on purpose: the mode holds). RC_OVERRIDE_TIME as ArduPilot's: -1 never times out, 0 turns overrides off.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from autopilot.core.flight import FlightCore
from autopilot.core.params import ParamSet

from .outbox import Reply

INT16_MAX = 32767  # MANUAL_CONTROL: the axis is not used (ArduPilot: the override is released)
UINT16_MAX = 65535  # RC_CHANNELS_OVERRIDE: the channel is ignored
RC3_MIN_PWM, RC3_MAX_PWM = 1000, 2000  # ArduPilot SITL's throttle channel range
STICK_MAX = 1000.0


def stick_of_pwm(pwm_us: int) -> float:
    """The throttle stick (0 … 1000) of a throttle channel's PWM (µs)."""
    span = RC3_MAX_PWM - RC3_MIN_PWM
    return min(max((pwm_us - RC3_MIN_PWM) * STICK_MAX / span, 0.0), STICK_MAX)


class PilotSticks:
    """Collaborators: the flight core (``pilot_input``), the parameter table (SYSID_MYGCS,
    RC_OVERRIDE_TIME, FS_THR_ENABLE), our system id, the two clocks and what to do when the failsafe starts
    (report it at once)."""

    def __init__(self, core: FlightCore, param_table: ParamSet, sysid: int, vehicle_time: Callable[[], float],
                 wall_time: Callable[[], float], on_lost: Callable[[], None]) -> None:  # fmt: skip
        self.core = core
        self.param_table = param_table
        self.sysid = sysid
        self.vehicle_time = vehicle_time
        self.wall_time = wall_time
        self.on_lost = on_lost
        self.last_stick_wall: float | None = None  # wall time of the last stick while one is held, else None

    def handlers(self) -> dict[str, Callable[[Any, Reply], None]]:
        return {"MANUAL_CONTROL": self.on_manual_control, "RC_CHANNELS_OVERRIDE": self.on_rc_override}

    def _in_control(self, msg: Any) -> bool:
        """From the ground station in control, with overrides on."""
        p = self.param_table
        return msg.get_srcSystem() == int(p["SYSID_MYGCS"]) and p["RC_OVERRIDE_TIME"] != 0.0

    def on_manual_control(self, msg: Any, reply: Reply) -> None:
        if not self._in_control(msg) or msg.target != self.sysid or msg.z < 0:
            return
        self._stick(None if msg.z == INT16_MAX else min(float(msg.z), STICK_MAX))

    def on_rc_override(self, msg: Any, reply: Reply) -> None:
        if not self._in_control(msg) or msg.chan3_raw == UINT16_MAX:
            return
        self._stick(None if msg.chan3_raw == 0 else stick_of_pwm(msg.chan3_raw))

    def _stick(self, stick: float | None) -> None:
        self.last_stick_wall = None if stick is None else self.wall_time()
        self.core.pilot_input(stick, self.vehicle_time())

    def check_link(self) -> None:
        """Wall-clock task: the stick stream lost for RC_OVERRIDE_TIME -> the throttle failsafe (FS_THR_ENABLE)."""
        last = self.last_stick_wall
        timeout_s = self.param_table["RC_OVERRIDE_TIME"]
        if last is None or timeout_s < 0.0 or (timeout_s and self.wall_time() - last <= timeout_s):
            return
        self.last_stick_wall = None
        # No stick from now on; the radio failsafe decides (none when RC_OVERRIDE_TIME 0 turned overrides off).
        action = int(self.param_table["FS_THR_ENABLE"]) if timeout_s else 0
        self.core.pilot_input(None, self.vehicle_time(), lost_action=action)
        if action:
            self.on_lost()
