"""The two identities side by side (docs/identities.md): every mode of one has its counterpart in the other or a
clear refusal, generated from the mode tables; every command is served under both, with what differs.

A test holds it (tests/unit/test_counterparts.py): each mode missing from an identity is refused there through the
command handler with the text shown here, and every command the handler serves has its row.
"""

from __future__ import annotations

from autopilot.core.mode_table import ARDUCOPTER_MODES, PX4_MODES, ModeTable
from autopilot.core.records import Mode
from autopilot.wire.dialect import MAV

# What each core mode does (the core's, whichever identity names it).
BEHAVIOUR = {
    Mode.ALT_HOLD: "holds the altitude it had; the throttle stick climbs and descends",
    Mode.LOITER: "stops (ALT_ACC_MAX) and holds; the throttle stick climbs and descends",
    Mode.GUIDED: "altitude targets from the ground station (NAV_TAKEOFF, DO_REPOSITION, DO_CHANGE_ALTITUDE)",
    Mode.BRAKE: "stops as hard as ArduCopter's BRAKE and holds",
    Mode.RTL: "climbs to RTL_ALT, waits RTL_LOIT_TIME over home, lands, disarms",
    Mode.LAND: "descends at LAND_SPEED, disarms on touchdown",
    Mode.AUTO: "flies the stored mission",
    Mode.TAKEOFF: "climbs to the takeoff altitude, then Hold",
    Mode.OFFBOARD: "follows the SET_POSITION_TARGET_LOCAL_NED stream (z, vz); its loss flies OFB_LOSS_ACT",
}
# Where an identity has no number for a core mode: how that mode is still reached there, or that it is not.
NOT_IN = {
    ("ArduCopter", Mode.TAKEOFF): "none: NAV_TAKEOFF in GUIDED takes off (refused in any other mode)",
    ("ArduCopter", Mode.OFFBOARD): "none: SET_POSITION_TARGET_* are GUIDED's altitude targets",
    ("PX4", Mode.BRAKE): "none to select; a failsafe's brake and QGC's Pause (DO_REPOSITION, no altitude) show as Hold",
}
REFUSAL = "DO_SET_MODE / SET_MODE with another identity's number: DENIED, `Mode: N unknown (...)`"

# Every command served, and what differs between the identities (the same handler serves both).
COMMANDS = {
    MAV.MAV_CMD_COMPONENT_ARM_DISARM: ("same", "same; arming in Mission starts the mission"),
    MAV.MAV_CMD_NAV_TAKEOFF: (
        "armed, in GUIDED; param7 above home",
        "any mode, armed or not (Takeoff mode, takes off when armed); param7 AMSL",
    ),
    MAV.MAV_CMD_NAV_LAND: ("LAND", "Land"),
    MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH: ("RTL", "Return"),
    MAV.MAV_CMD_DO_SET_MODE: ("param2 the mode number", "param2 the main mode, param3 the sub mode"),
    MAV.MAV_CMD_DO_CHANGE_ALTITUDE: ("in GUIDED", "in Hold"),
    MAV.MAV_CMD_DO_REPOSITION: (
        "altitude in GUIDED",
        "CHANGE_MODE switches to Hold; no altitude: Pause (stop and hold)",
    ),
    MAV.MAV_CMD_MISSION_START: (
        "needs a NAV_TAKEOFF first on the ground",
        "takes off to the first item's altitude without one",
    ),
    MAV.MAV_CMD_DO_SET_MISSION_CURRENT: ("same", "same"),
    MAV.MAV_CMD_SET_MESSAGE_INTERVAL: ("same", "same"),
    MAV.MAV_CMD_GET_MESSAGE_INTERVAL: ("same", "same"),
    MAV.MAV_CMD_REQUEST_MESSAGE: ("same", "same (COMPONENT_METADATA, AVAILABLE_MODES: DENIED)"),
    MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: ("ArduCopter's bits, C-cast parameters", "PX4's, byte-wise"),
    MAV.MAV_CMD_REQUEST_PROTOCOL_VERSION: ("same", "same"),
    MAV.MAV_CMD_GET_HOME_POSITION: ("same", "same"),
    MAV.MAV_CMD_PREFLIGHT_CALIBRATION: ("barometer only", "barometer only"),
    MAV.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: ("same", "same"),
    MAV.MAV_CMD_INJECT_FAILURE: ("gated by SIM_FAIL_EN", "gated by SYS_FAILURE_EN (the same parameter)"),
}
TABLES = (ARDUCOPTER_MODES, PX4_MODES)


def _cell(table: ModeTable, mode: Mode) -> str:
    if mode in table:
        return f"{table.name_of(mode)} ({table.number_of(mode)})"
    return NOT_IN[(table.identity, mode)]


def markdown() -> str:
    rows = ["| core mode | ArduCopter (custom_mode) | PX4 (custom_mode) | what it does |", "|---|---|---|---|"]
    for mode in Mode:
        cells = " | ".join(_cell(t, mode) for t in TABLES)
        rows.append(f"| {mode.name} | {cells} | {BEHAVIOUR[mode]} |")
    rows += ["", f"Refused in either: {REFUSAL}.", "", "| command | ArduCopter | PX4 |", "|---|---|---|"]
    names = {v: k for k, v in vars(MAV).items() if k.startswith("MAV_CMD_") and isinstance(v, int)}
    for command, (ardu, px4) in COMMANDS.items():
        rows.append(f"| {names[command].removeprefix('MAV_CMD_')} ({command}) | {ardu} | {px4} |")
    return "\n".join(rows)
