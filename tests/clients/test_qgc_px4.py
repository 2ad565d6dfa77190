"""QGroundControl's PX4 plugin, played message for message over pymavlink (no QGC binary), against ``--identity px4``.

QGC picks PX4FirmwarePlugin for HEARTBEAT autopilot = PX4, and then (its PX4FirmwarePlugin, Vehicle,
InitialConnectStateMachine, ComponentInformationManager, StandardModes and ParameterManager sources):
- connects: AUTOPILOT_VERSION by MAV_CMD_REQUEST_MESSAGE (it warns below PX4 1.4.1); COMPONENT_METADATA (397) by
  MAV_CMD_REQUEST_MESSAGE for the parameter and event metadata, and AVAILABLE_MODES (435) for the standard modes;
  this vehicle has neither message and answers DENIED ("Request: message ... not available"): QGC then uses the PX4
  parameter metadata and mode list built into its plugin, as it does for a PX4 older than 1.14. Parameters by
  PARAM_REQUEST_LIST (PX4: no parameter file over FTP), INT32 byte-wise; the mission list (no fence or rally: their
  capability bits are clear, so QGC does not ask);
- Takeoff button (guidedModeTakeoff): NAV_TAKEOFF with param7 = the vehicle's AMSL altitude + the height, sent
  disarmed, then on its ACCEPTED the arm (the vehicle takes off when armed in Takeoff, then holds);
- Change altitude: DO_REPOSITION (CHANGE_MODE, param7 = home AMSL + the new height); Pause: DO_REPOSITION with NaN
  everywhere; RTL, Land: the mode by SET_MODE (PX4's plugin does not use DO_SET_MODE), validated by HEARTBEAT;
- Start Mission (startMission): the Mission mode by SET_MODE, then arm; PX4 takes off by itself.
QGC's PX4 "flying" comes from EXTENDED_SYS_STATE's landed_state. Holds are judged on the simulator's truth and the
vehicle's clock; QGC's timeouts are wall time, so the vehicle runs paced.
QGC's PX4 plans have no home item (PX4FirmwarePlugin::sendHomePositionToVehicle is false): seq 0 is the first item
to fly, and MISSION_CURRENT and MISSION_ITEM_REACHED number the items so.
"""

from __future__ import annotations

import math
import struct

import pytest

from .helpers import CLIENT_SPEED
from .test_qgc_arducopter import Qgc
from .test_qgc_sequence import mavlink

pytestmark = pytest.mark.clients

SPEED = CLIENT_SPEED
HOLD, TAKEOFF, RETURN, LAND, MISSION = 0x03040000, 0x02040000, 0x05040000, 0x06040000, 0x04040000
CHANGE_MODE = 1  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
COMPONENT_METADATA, AVAILABLE_MODES = 397, 435
NAN = math.nan
HOLD_S = 3.0  # each plan item's hold (param1), so the test sees the waypoint held


class QgcPx4(Qgc):
    def __init__(self, url: str) -> None:
        super().__init__(url)
        self.true_alt_m = math.nan
        self.modes_seen: list[int] = []
        self.landed_state = 0
        self.reached: list[int] = []

    def watch(self, msg) -> None:
        super().watch(msg)
        kind = msg.get_type()
        if kind == "SIM_STATE":
            self.true_alt_m = msg.alt
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append(msg.seq)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            if not self.modes_seen or self.modes_seen[-1] != msg.custom_mode:
                self.modes_seen.append(msg.custom_mode)

    def set_mode(self, mode: int) -> None:
        """PX4FirmwarePlugin's _setFlightModeAndValidate: SET_MODE (no ACK expected), a HEARTBEAT showing it."""
        for _ in range(3):
            self.conn.mav.set_mode_send(self.sysid, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
            try:
                self.recv(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == mode, 1.3, f"mode {mode:#x}")
                return
            except pytest.fail.Exception:
                continue
        pytest.fail(f"QGC: mode {mode:#x} not shown by a HEARTBEAT after 3 tries", pytrace=False)

    def request_message(self, msg_id: int) -> int:
        return self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id)

    def takeoff_button(self, home_amsl_m: float, alt_m: float) -> None:
        amsl = home_amsl_m + alt_m  # QGC: vehicle AMSL altitude + the height (on the ground: home's)
        result = self.command(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, amsl)
        assert result == mavlink.MAV_RESULT_ACCEPTED
        assert self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED

    def reposition(self, amsl: float) -> int:
        return self.command(mavlink.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, NAN, NAN, NAN, amsl)


def connect(qgc: QgcPx4) -> dict:
    found: dict = {}
    qgc.conn.mav.command_long_send(
        qgc.sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
    )
    version = qgc.recv(lambda m: m.get_type() == "AUTOPILOT_VERSION", 5.0, "AUTOPILOT_VERSION")
    ack = qgc.recv(lambda m: m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE, 5.0, "ACK")
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    sw = version.flight_sw_version
    assert (sw >> 24, (sw >> 16) & 0xFF) >= (1, 4), "QGC would warn: PX4 older than 1.4.1"
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    found["version"] = f"{sw >> 24}.{(sw >> 16) & 0xFF}.{(sw >> 8) & 0xFF} type {sw & 0xFF}"
    for name, msg_id in (("COMPONENT_METADATA", COMPONENT_METADATA), ("AVAILABLE_MODES", AVAILABLE_MODES)):
        found[name] = qgc.request_message(msg_id)  # QGC falls back to its built-in metadata / mode list
        assert found[name] != mavlink.MAV_RESULT_ACCEPTED
    qgc.conn.mav.param_request_list_send(qgc.sysid, 1)
    values = {}
    while True:
        m = qgc.recv(lambda m: m.get_type() == "PARAM_VALUE", 5.0, "PARAM_VALUE")
        values[m.param_id] = m
        if len(values) == m.param_count:
            break
    fail_en = values["SYS_FAILURE_EN"]
    assert fail_en.param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", fail_en.param_value))[0] == 0  # byte-wise, as QGC reads PX4's
    assert "MIS_TAKEOFF_ALT" in values and "TKOFF_ALT" not in values
    found["params"] = len(values)
    qgc.conn.mav.mission_request_list_send(qgc.sysid, 1, 0)
    qgc.recv(lambda m: m.get_type() == "MISSION_COUNT" and m.mission_type == 0, 5.0, "MISSION_COUNT")
    return found


def upload(qgc: QgcPx4, items: list[tuple[int, float]]) -> None:
    """PlanManager's write for PX4: no home item, seq 0 is the first (command, relative altitude) item."""
    qgc.conn.mav.mission_count_send(qgc.sysid, 1, len(items), 0)
    while True:
        m = qgc.recv(lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK"), 5.0, "MISSION_REQUEST_INT")
        if m.get_type() == "MISSION_ACK":
            assert m.type == mavlink.MAV_MISSION_ACCEPTED, m
            return
        command, alt = items[m.seq]
        qgc.conn.mav.mission_item_int_send(qgc.sysid, 1, m.seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command,
                                           0, 1, HOLD_S, 0, 0, NAN, 473977418, 85455939, alt, 0)  # fmt: skip


def wait_true(qgc: QgcPx4, pred, wall_s: float, what: str) -> None:
    qgc.recv(lambda m: m.get_type() == "SIM_STATE" and pred(m.alt), wall_s, what)


def test_qgc_px4_buttons(sitl_factory):
    vehicle = sitl_factory(speed=SPEED, connect=False, autopilot_args=["--identity", "px4"])
    qgc = QgcPx4(vehicle.urls["gcs"])
    try:
        hb = qgc.recv(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, 30, "HEARTBEAT")
        qgc.sysid = hb.get_srcSystem()
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4 and hb.custom_mode == HOLD
        info = connect(qgc)
        home = qgc.recv(lambda m: m.get_type() == "HOME_POSITION", 30.0, "HOME_POSITION").altitude / 1000.0
        qgc.recv(
            lambda m: (
                m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
            ),
            30.0,
            "pre-arm checks passing",
        )
        # Flight 1: Takeoff, Change altitude, Pause, RTL.
        qgc.takeoff_button(home, 10.0)
        qgc.hold(10.0, 0.3, 3.0)
        assert TAKEOFF in qgc.modes_seen and qgc.modes_seen[-1] == HOLD, [hex(m) for m in qgc.modes_seen]
        assert qgc.reposition(home + 15.0) == mavlink.MAV_RESULT_ACCEPTED
        qgc.hold(15.0, 0.3, 3.0)
        assert qgc.reposition(home + 30.0) == mavlink.MAV_RESULT_ACCEPTED
        wait_true(qgc, lambda a: a > 20.0, 30.0, "climbing past 20 m")
        assert qgc.reposition(NAN) == mavlink.MAV_RESULT_ACCEPTED  # Pause: stops below 30 m and holds (Hold)
        paused = qgc.true_alt_m
        qgc.hold(paused + 0.5, 1.0, 5.0)
        assert qgc.alt_m < 28.0 and qgc.hb.custom_mode == HOLD
        qgc.set_mode(RETURN)
        qgc.wait_landed_and_disarmed()
        assert abs(qgc.true_alt_m) < 0.3, f"RTL landed at {qgc.true_alt_m:.2f} m"
        # Flight 2: Takeoff, Land.
        qgc.takeoff_button(home, 8.0)
        qgc.hold(8.0, 0.3, 3.0)
        qgc.set_mode(LAND)
        qgc.wait_landed_and_disarmed()
        # Start Mission: QGC's PX4 plan (takeoff first, no home item), Mission mode, then arm.
        upload(qgc, [(mavlink.MAV_CMD_NAV_TAKEOFF, 6.0), (mavlink.MAV_CMD_NAV_WAYPOINT, 12.0),
                     (mavlink.MAV_CMD_NAV_LAND, 0.0)])  # fmt: skip
        qgc.set_mode(MISSION)
        assert qgc.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        qgc.hold(12.0, 0.3, 1.0)  # within the waypoint's HOLD_S
        qgc.wait_landed_and_disarmed()
        assert abs(qgc.true_alt_m) < 0.3
        assert qgc.reached[:2] == [0, 1], qgc.reached  # the takeoff (item 0), then the waypoint
    finally:
        qgc.conn.close()
    print(f"\nQGC PX4 plugin: {info}; modes seen {[hex(m) for m in qgc.modes_seen]}")
