"""The parameter table as an identity's ground stations see it: each parameter's name, MAV_PARAM_TYPE and how its
value travels in PARAM_VALUE / PARAM_SET's float field.

ArduCopter and generic: the core's names, every value REAL32 (DESIGN.md section 5). PX4: PX4's names and units
where PX4 has the parameter (:data:`~autopilot.core.params_px4.PX4_PARAMS`), the core's elsewhere; INT32 for PX4's
INT32 parameters and the core's integer ones, carried byte-wise (the int32's four bytes in the float field: PX4's
``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``, which MAVSDK and QGroundControl follow for PX4).
"""

from __future__ import annotations

import math
import struct
from typing import Any

from autopilot.core.params import PARAM_INDEX, PARAMS, ParamSet, as_real32
from autopilot.core.params_px4 import BY_CORE, Px4Param, to_core, to_px4

from .identity import Identity

MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32 = 6, 9  # MAV_PARAM_TYPE
_F32, _I32 = struct.Struct("<f"), struct.Struct("<i")
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


def int32_bytewise(value: int) -> float:
    """An INT32 parameter's value as the float whose four bytes are the int32's (PARAM_ENCODE_BYTEWISE)."""
    return _F32.unpack(_I32.pack(value))[0]


def int32_of(param_value: float) -> int:
    """The int32 carried byte-wise in a received float field."""
    return _I32.unpack(_F32.pack(param_value))[0]


class ParamNames:
    """Index order is the core table's; names, types and conversions the identity's."""

    def __init__(self, identity: Identity) -> None:
        px4 = identity is Identity.PX4
        self._rows: list[Px4Param | None] = [BY_CORE.get(s.name) if px4 else None for s in PARAMS]
        self.names = [row.name if row else s.name for row, s in zip(self._rows, PARAMS, strict=True)]
        self.types = [
            MAV_PARAM_TYPE_INT32 if px4 and (row.int32 if row else s.integer) else MAV_PARAM_TYPE_REAL32
            for row, s in zip(self._rows, PARAMS, strict=True)
        ]
        self.index = PARAM_INDEX if not px4 else {name: i for i, name in enumerate(self.names)}
        self.count = len(PARAMS)

    def core_name(self, index: int) -> str:
        return PARAMS[index].name

    def encode(self, index: int, params: ParamSet) -> float:
        """Parameter ``index``'s value as PARAM_VALUE.param_value carries it."""
        value = params[PARAMS[index].name]
        row = self._rows[index]
        if row is not None:
            value = to_px4(row, value)
        if self.types[index] == MAV_PARAM_TYPE_INT32:
            return int32_bytewise(int(min(max(round(value), INT32_MIN), INT32_MAX)))
        return as_real32(value)

    def decode(self, index: int, param_value: object) -> tuple[Any, str]:
        """A PARAM_SET's value for parameter ``index`` in the core's unit (NaN and why, when it has none); the
        core's table checks the range."""
        if not isinstance(param_value, float):
            return param_value, ""  # not a number: the table's check says so
        value = float(int32_of(param_value)) if self.types[index] == MAV_PARAM_TYPE_INT32 else param_value
        row = self._rows[index]
        if row is None:
            return value, ""
        core, why = to_core(row, value)
        return (math.nan, why) if core is None else (core, "")
