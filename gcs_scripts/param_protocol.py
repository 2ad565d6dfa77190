"""The MAVLink parameter protocol (common.xml PARAM_REQUEST_READ, PARAM_SET, PARAM_REQUEST_LIST) as methods of
:class:`gcs_scripts.client.VehicleClient`, which inherits them. A set is confirmed by the vehicle's PARAM_VALUE
echo, and an echo that differs means the vehicle rejected the value.

Values on the wire: an ArduPilot vehicle sends every parameter as a REAL32 value cast from its type
(PARAM_ENCODE_C_CAST), so the float is the value. A PX4 vehicle (HEARTBEAT ``autopilot`` MAV_AUTOPILOT_PX4) sends an
INT32 parameter as the float whose four bytes are the int32's (PARAM_ENCODE_BYTEWISE), as MAVSDK and QGroundControl
read it: such values are decoded here, and a set of one is encoded the same way with the type the vehicle gave
(read first when not yet seen)."""

from __future__ import annotations

import math
import struct
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .errors import VehicleError
from .state import VehicleState

_F32, _I32 = struct.Struct("<f"), struct.Struct("<i")


class ParamProtocol:
    """Needs the client's ``conn``, ``sysid``, ``compid``, ``state``, ``recv``, ``pump`` and ``catch_up``.

    A single read or write first catches up with the link: a client that has not read for a while has a backlog of
    telemetry (a lockstep vehicle sends tens of vehicle seconds' worth per wall second), and the answer queues
    behind it; the retries' wall-clock windows would run out while the backlog is read."""

    conn: Any
    sysid: int | None
    compid: int
    state: VehicleState
    bytewise: bool  # the vehicle encodes INT32 parameters bytewise (PX4)
    param_types: dict[str, int]  # MAV_PARAM_TYPE of each parameter seen

    def param_value(self, msg: Any) -> float:
        """A PARAM_VALUE's value as a number (decoded when the vehicle encodes INT32 bytewise); notes its type."""
        self.param_types[msg.param_id] = msg.param_type
        if self.bytewise and msg.param_type == mavlink.MAV_PARAM_TYPE_INT32:
            return float(_I32.unpack(_F32.pack(msg.param_value))[0])
        return msg.param_value

    def catch_up(self, wall_s: float = 2.0) -> bool:
        raise NotImplementedError  # the client's

    def param_get(self, name: str, timeout_s: float = 2.0, retries: int = 3) -> float:
        name = name.upper()
        self.catch_up()
        for _ in range(retries):
            self.conn.mav.param_request_read_send(self.sysid or 1, self.compid, name.encode(), -1)
            end = time.monotonic() + timeout_s / retries
            while time.monotonic() < end:
                msg = self.recv(("PARAM_VALUE",), timeout_s=end - time.monotonic())
                if msg is not None and msg.param_id == name:
                    return self.param_value(msg)
        raise VehicleError(f"parameter {name}: no PARAM_VALUE (unknown name?)")

    def param_set(self, name: str, value: float, timeout_s: float = 2.0, retries: int = 3) -> float:
        """Set and return the echoed value; raises :class:`VehicleError` if the echo differs (rejected)."""
        name = name.upper()
        if self.bytewise and name not in self.param_types:
            self.param_get(name, timeout_s)  # its type: an INT32 is sent as its bytes
        self.catch_up()
        n_texts = len(self.state.texts)
        wire, ptype = float(value), mavlink.MAV_PARAM_TYPE_REAL32
        if self.bytewise and self.param_types.get(name) == mavlink.MAV_PARAM_TYPE_INT32:
            if not (math.isfinite(value) and value == int(value) and -(2**31) <= value < 2**31):
                raise VehicleError(f"parameter {name} = {value}: an INT32 parameter takes a whole number")
            wire, ptype = _F32.unpack(_I32.pack(int(value)))[0], mavlink.MAV_PARAM_TYPE_INT32
        for _ in range(retries):
            self.conn.mav.param_set_send(self.sysid or 1, self.compid, name.encode(), wire, ptype)
            end = time.monotonic() + timeout_s / retries
            while time.monotonic() < end:
                msg = self.recv(("PARAM_VALUE",), timeout_s=end - time.monotonic())
                if msg is not None and msg.param_id == name:
                    echo = self.param_value(msg)
                    if not math.isclose(echo, float(value), rel_tol=1e-6, abs_tol=1e-9):
                        self.pump(0.05)
                        reason = "; ".join(self.state.texts[n_texts:]) or "rejected"
                        raise VehicleError(f"parameter {name} = {value}: {reason} (value stays {echo:g})")
                    return echo
        raise VehicleError(f"parameter {name}: no PARAM_VALUE echo (unknown name?)")

    def param_list(self, timeout_s: float = 5.0) -> dict[str, float]:
        """Full download by PARAM_REQUEST_LIST, re-reading missing indices individually."""
        got: dict[int, tuple[str, float]] = {}
        count = None
        self.conn.mav.param_request_list_send(self.sysid or 1, self.compid)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and (count is None or len(got) < count):
            msg = self.recv(("PARAM_VALUE",), timeout_s=0.3)
            if msg is None:
                if count is not None:
                    for i in range(count):
                        if i not in got:
                            self.conn.mav.param_request_read_send(self.sysid or 1, self.compid, b"", i)
                continue
            count = msg.param_count
            got[msg.param_index] = (msg.param_id, self.param_value(msg))
        if count is None or len(got) < count:
            raise VehicleError(f"parameter download incomplete: {len(got)} of {count}")
        return {name: value for _i, (name, value) in sorted(got.items())}
