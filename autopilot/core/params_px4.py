"""PX4's names for the parameters this vehicle has: one table mapping each to the core parameter it is, with the unit
conversion, so a value set under one identity means the same under the other (the core only ever holds its own
names; the store keeps those).

Each row: PX4's name, type (INT32 or REAL32, as PX4's ``*_params.yaml`` / ``*_params.c`` declare it) and unit; the
core parameter; the factor (PX4 value = core value × factor) or, for an enumeration, the values both ways. Under
``--identity px4`` the parameter protocol serves these names in place of the core's (every other parameter keeps its
name; the core's integer ones are INT32 there), INT32 values byte-wise as PX4 encodes them (the shell's
``param_names``).

Not mapped, with why: RTL_DESCEND_ALT (RTL here returns at RTL_ALT and lands from there: there is no lower loiter
altitude).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

from .params import SPECS


class Px4Param(NamedTuple):
    name: str  # PX4's
    core: str  # the core parameter (autopilot.core.params) it is
    unit: str  # PX4's
    int32: bool = False  # PX4 declares it INT32 (else REAL32)
    factor: float = 1.0  # PX4 value = core value * factor
    values: Mapping[int, int] | None = None  # an enumeration: PX4 value -> core value (instead of the factor)
    doc: str = ""


# NAV_DLL_ACT (PX4: 0 disabled, 1 Hold, 2 Return, 3 Land; 5 Terminate and 6 Lockdown have no counterpart) ->
# FS_GCS_ENABLE (ArduCopter's: 0 off, 7 brake, 1 RTL, 5 land).
DLL_ACT = {0: 0, 1: 7, 2: 1, 3: 5}

PX4_PARAMS: tuple[Px4Param, ...] = (
    Px4Param("MIS_TAKEOFF_ALT", "TKOFF_ALT", "m", doc="Takeoff altitude (NAV_TAKEOFF without one, Takeoff mode)"),
    Px4Param("MPC_Z_VEL_MAX_UP", "ALT_CLIMB_MAX", "m/s", doc="Largest climb rate"),
    Px4Param("MPC_Z_VEL_MAX_DN", "ALT_SINK_MAX", "m/s", doc="Largest descent rate"),
    Px4Param("MPC_LAND_SPEED", "LAND_SPEED", "m/s", factor=0.01, doc="Landing descent rate"),
    Px4Param("RTL_RETURN_ALT", "RTL_ALT", "m", factor=0.01, doc="Return altitude above home"),
    Px4Param("RTL_LAND_DELAY", "RTL_LOIT_TIME", "s", factor=0.001, doc="Return: wait over home before landing"),
    Px4Param("COM_DISARM_LAND", "DISARM_DELAY", "s", doc="Auto-disarm after landing"),
    Px4Param("COM_DL_LOSS_T", "FS_GCS_TIMEOUT", "s", int32=True, doc="Data link lost after this time"),
    Px4Param(
        "NAV_DLL_ACT",
        "FS_GCS_ENABLE",
        "",
        int32=True,
        values=DLL_ACT,
        doc="Data link loss: 0 off, 1 Hold, 2 Return, 3 Land",
    ),  # fmt: skip
    Px4Param("COM_OF_LOSS_T", "OFB_LOSS_T", "s", doc="Offboard setpoints lost after this time"),
    Px4Param(
        "COM_OBL_RC_ACT",
        "OFB_LOSS_ACT",
        "",
        int32=True,
        doc="Offboard lost: 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold",
    ),  # fmt: skip
    Px4Param(
        "MPC_THR_HOVER", "MOT_THST_HOVER", "", doc="Hover thrust, a fraction of the output range (0: the model's)"
    ),
    Px4Param("SYS_FAILURE_EN", "SIM_FAIL_EN", "", int32=True, doc="1: MAV_CMD_INJECT_FAILURE accepted"),
)
BY_CORE: dict[str, Px4Param] = {p.core: p for p in PX4_PARAMS}
BY_NAME: dict[str, Px4Param] = {p.name: p for p in PX4_PARAMS}


def to_px4(row: Px4Param, core_value: float) -> float:
    """The core value in PX4's unit (an enumeration: PX4's value for it, the nearest in meaning)."""
    if row.values is not None:
        back = {core: px4 for px4, core in row.values.items()}
        return float(back.get(int(core_value), _nearest(row, int(core_value))))
    value = core_value * row.factor
    return float(round(value)) if row.int32 else value


def to_core(row: Px4Param, px4_value: float) -> tuple[float | None, str]:
    """(the core value, "") for a PX4 value, or (None, why) when it has no counterpart here."""
    if not math.isfinite(px4_value):
        return None, f"{row.name}: value must be finite"
    if row.values is not None:
        if px4_value not in row.values:
            return None, f"{row.name}: {px4_value:g} not available here ({row.doc.split(': ', 1)[-1]})"
        return float(row.values[int(px4_value)]), ""
    return px4_value / row.factor, ""


def _nearest(row: Px4Param, core_value: int) -> int:
    """For a core value the enumeration does not list (FS_GCS_ENABLE 2, 3, 4, 6: ArduCopter's fallbacks), PX4's
    value for the mode the core flies then (failsafes.GCS_FS_MODES: RTL for 2, 3, 6 and land for 4)."""
    return {2: 2, 3: 2, 4: 3, 6: 2}.get(core_value, 0)


def markdown_table() -> str:
    """The PX4 names' table for the parameter reference (docs/reference/parameters.md)."""
    rows = ["| PX4 name | type | PX4 unit | parameter | conversion | description |", "|---|---|---|---|---|---|"]
    for p in PX4_PARAMS:
        spec = SPECS[p.core]
        if p.values is not None:
            conv = ", ".join(f"{px4} = {core}" for px4, core in p.values.items())
        else:
            conv = "same" if p.factor == 1.0 else f"× {p.factor:g} (from {spec.unit})"
        kind = "INT32" if p.int32 else "REAL32"
        rows.append(f"| `{p.name}` | {kind} | {p.unit} | `{p.core}` | {conv} | {p.doc} |")
    return "\n".join(rows)
