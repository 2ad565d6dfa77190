"""What the client knows of the vehicle, and how each message it receives updates that.

Modes are ArduCopter's custom-mode numbers; the landed state is EXTENDED_SYS_STATE's (MAVLink common.xml,
MAV_LANDED_STATE); altitudes and climb rates are positive up, converted from MAVLink's NED mm and cm/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

# A copy of the autopilot's Mode (gcs_scripts never imports the autopilot): tests/unit/test_mode_tables.py holds them
# equal.
MODES = {"ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9, "BRAKE": 17}
MODE_NAMES = {v: k for k, v in MODES.items()}
LANDED = {
    mavlink.MAV_LANDED_STATE_ON_GROUND: "ON_GROUND",
    mavlink.MAV_LANDED_STATE_IN_AIR: "IN_AIR",
    mavlink.MAV_LANDED_STATE_TAKEOFF: "TAKEOFF",
    mavlink.MAV_LANDED_STATE_LANDING: "LANDING",
    mavlink.MAV_LANDED_STATE_UNDEFINED: "UNDEFINED",
}
IN_AIR_STATES = ("TAKEOFF", "IN_AIR", "LANDING")


@dataclass
class VehicleState:
    """What the client knows of the vehicle, updated from every message received."""

    time_s: float = math.nan  # vehicle time (time_boot_ms)
    alt_m: float = math.nan  # relative altitude (GLOBAL_POSITION_INT)
    climb_mps: float = math.nan
    true_alt_m: float = math.nan  # SIM_STATE (SITL truth)
    true_climb_mps: float = math.nan
    armed: bool = False
    mode: str = "?"
    custom_mode: int = -1
    system_status: int = 0
    landed: str = "UNDEFINED"
    thrust_pct: float = math.nan
    est_ratio: float = math.nan
    texts: list = field(default_factory=list)

    def apply(self, msg, msg_type: str, vehicle_compid: int) -> None:
        """Take in one message of the vehicle's system (``msg_type`` is ``msg.get_type()``)."""
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None and msg_type != "SCALED_PRESSURE":
            self.time_s = tb / 1000.0
        if msg_type == "HEARTBEAT" and msg.get_srcComponent() == vehicle_compid:
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = msg.custom_mode
            self.mode = MODE_NAMES.get(msg.custom_mode, str(msg.custom_mode))
            self.system_status = msg.system_status
        elif msg_type == "GLOBAL_POSITION_INT":
            self.alt_m = msg.relative_alt / 1000.0
            self.climb_mps = -msg.vz / 100.0
        elif msg_type == "EXTENDED_SYS_STATE":
            self.landed = LANDED.get(msg.landed_state, str(msg.landed_state))
        elif msg_type == "SIM_STATE":
            self.true_alt_m = msg.alt
            self.true_climb_mps = -msg.vd
        elif msg_type == "VFR_HUD":
            self.thrust_pct = msg.throttle
        elif msg_type == "ESTIMATOR_STATUS":
            self.est_ratio = msg.pos_vert_ratio
        elif msg_type == "STATUSTEXT":
            self.texts.append(msg.text)
            del self.texts[:-100]
