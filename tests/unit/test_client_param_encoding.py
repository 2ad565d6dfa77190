"""The client's parameter values on the wire: C_CAST floats from ArduPilot, INT32 bytes from PX4
(PARAM_ENCODE_BYTEWISE), decoded on the way in and encoded on the way out (gcs_scripts/param_protocol.py)."""

import struct
from types import SimpleNamespace

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from gcs_scripts.errors import VehicleError
from gcs_scripts.param_protocol import ParamProtocol

pytestmark = pytest.mark.unit


def as_float(i: int) -> float:
    return struct.unpack("<f", struct.pack("<i", i))[0]


class Rig(ParamProtocol):
    """A parameter protocol whose link answers PARAM_SET with the echo a vehicle of that encoding sends."""

    def __init__(self, bytewise: bool, ptype: int) -> None:
        self.bytewise, self.param_types, self.sysid, self.compid = bytewise, {}, 1, 1
        self.state = SimpleNamespace(texts=[])
        self.sent: list[tuple] = []
        self.ptype, self.queue = ptype, []
        self.conn = SimpleNamespace(mav=SimpleNamespace(param_set_send=self._set, param_request_read_send=self._read))
        self.stored = as_float(7) if bytewise and ptype == M.MAV_PARAM_TYPE_INT32 else 7.0

    def _msg(self, name: bytes, value: float):
        return SimpleNamespace(param_id=name.decode(), param_value=value, param_type=self.ptype)

    def _set(self, _s, _c, name, value, ptype):
        self.sent.append((value, ptype))
        self.stored = value
        self.queue.append(self._msg(name, value))

    def _read(self, _s, _c, name, _i):
        self.queue.append(self._msg(name, self.stored))

    def catch_up(self, wall_s: float = 2.0) -> bool:
        return True

    def recv(self, types=None, timeout_s: float = 1.0):
        return self.queue.pop(0) if self.queue else None

    def pump(self, wall_s: float = 0.0) -> None:
        pass


def test_a_px4_int32_is_decoded_and_set_as_its_bytes():
    rig = Rig(bytewise=True, ptype=M.MAV_PARAM_TYPE_INT32)
    assert rig.param_get("SYS_FAILURE_EN") == 7.0  # the float's bytes are the int32 7
    assert rig.param_set("SYS_FAILURE_EN", 1) == 1.0
    assert rig.sent == [(as_float(1), M.MAV_PARAM_TYPE_INT32)]
    with pytest.raises(VehicleError, match="whole number"):
        rig.param_set("SYS_FAILURE_EN", 1.5)


def test_a_px4_int32_not_seen_yet_is_read_first_for_its_type():
    rig = Rig(bytewise=True, ptype=M.MAV_PARAM_TYPE_INT32)
    assert rig.param_set("COM_RC_IN_MODE", 4) == 4.0
    assert rig.sent == [(as_float(4), M.MAV_PARAM_TYPE_INT32)]


def test_px4_reals_and_every_ardupilot_value_are_floats():
    for bytewise, ptype in ((True, M.MAV_PARAM_TYPE_REAL32), (False, M.MAV_PARAM_TYPE_INT32)):
        rig = Rig(bytewise=bytewise, ptype=ptype)
        assert rig.param_get("TKOFF_ALT") == 7.0
        assert rig.param_set("TKOFF_ALT", 2.5) == 2.5
        assert rig.sent == [(2.5, M.MAV_PARAM_TYPE_REAL32)]
