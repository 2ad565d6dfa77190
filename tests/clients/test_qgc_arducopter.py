"""QGroundControl's ArduCopter plugin, played message for message over pymavlink (no QGC binary).

QGC picks its ArduCopter plugin for HEARTBEAT autopilot = ARDUPILOTMEGA with a multirotor type, and then (from
its APMFirmwarePlugin / ArduCopterFirmwarePlugin / Vehicle / ParameterManager sources):
- connects: AUTOPILOT_VERSION by MAV_CMD_REQUEST_MESSAGE; parameters first over MAVLink FTP (``@PARAM/param.pck``;
  a FileNotFound NAK sends it to PARAM_REQUEST_LIST at once); REQUEST_DATA_STREAM for the APM stream groups; the
  mission, fence and rally lists;
- Takeoff button: DO_SET_MODE GUIDED and a HEARTBEAT showing it (3 tries of 1.3 s), arm and the armed HEARTBEAT
  within 1.5 s, NAV_TAKEOFF with param7 = the altitude above home;
- Change altitude: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_OFFSET_NED, type_mask 0xFFF8, z = -delta;
- Pause: mode BRAKE; RTL: mode RTL; Land: mode LAND;
- "flying" = armed and HEARTBEAT system_status ACTIVE, CRITICAL or EMERGENCY; it re-requests its streams when
  BATTERY_STATUS or HOME_POSITION has been missing for 10 s.
Holds are judged on the vehicle's clock (GLOBAL_POSITION_INT.time_boot_ms); QGC's own timeouts are wall time, so the
vehicle runs paced.
"""

from __future__ import annotations

import struct
import time

import pytest

from .helpers import CLIENT_SPEED
from .test_qgc_sequence import Gcs, mavlink

pytestmark = pytest.mark.clients

SPEED = CLIENT_SPEED
FLYING_STATES = {mavlink.MAV_STATE_ACTIVE, mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY}
STREAM_GAP_S = 10.0  # QGC re-requests streams after this much wall time without BATTERY_STATUS / HOME_POSITION
GUIDED, RTL, LAND, BRAKE = 4, 6, 9, 17
FTP_OPEN_RO, FTP_BURST_READ, FTP_TERMINATE, FTP_ACK, FTP_NAK = 4, 15, 1, 128, 129
FTP_ERR_EOF, FTP_ERR_NOT_FOUND = 6, 10
APM_STREAMS = (  # APMFirmwarePlugin::initializeStreamRates
    (mavlink.MAV_DATA_STREAM_RAW_SENSORS, 2),
    (mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 2),
    (mavlink.MAV_DATA_STREAM_RC_CHANNELS, 2),
    (mavlink.MAV_DATA_STREAM_POSITION, 3),
    (mavlink.MAV_DATA_STREAM_EXTRA1, 10),
    (mavlink.MAV_DATA_STREAM_EXTRA2, 10),
    (mavlink.MAV_DATA_STREAM_EXTRA3, 3),
)


class Qgc(Gcs):
    """The Gcs of the connect-sequence test, watching what QGC's plugin watches on every message."""

    def __init__(self, url: str) -> None:
        super().__init__(url)
        self.last = {"BATTERY_STATUS": None, "HOME_POSITION": None}
        self.worst_gap_s = {name: 0.0 for name in self.last}
        self.hb = None
        self.alt_m = float("nan")
        self.t_s = float("nan")
        self.flying_seen: list[tuple[float, bool]] = []  # (vehicle time, QGC's flying rule) per HEARTBEAT

    def watch(self, msg) -> None:
        now = time.monotonic()
        t = msg.get_type()
        if t in self.last:
            if self.last[t] is not None:
                self.worst_gap_s[t] = max(self.worst_gap_s[t], now - self.last[t])
            self.last[t] = now
        elif t == "HEARTBEAT" and msg.get_srcComponent() == 1:
            self.hb = msg
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.flying_seen.append((self.t_s, armed and msg.system_status in FLYING_STATES))
        elif t == "GLOBAL_POSITION_INT":
            self.alt_m, self.t_s = msg.relative_alt / 1000.0, msg.time_boot_ms / 1000.0

    def recv(self, pred, timeout_s: float, what: str):
        def seen(msg) -> bool:
            self.watch(msg)
            return pred(msg)

        return super().recv(seen, timeout_s, what)

    def flying(self) -> bool:
        return bool(self.flying_seen) and self.flying_seen[-1][1]

    def command(self, command: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.sysid, 1, command, 0, *p)
        ack = self.recv(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command, 5.0, f"ACK of {command}")
        return ack.result

    def set_mode(self, mode: int) -> None:
        """Vehicle::setFlightMode for APM, then QGC's wait for the HEARTBEAT showing it (3 × 1.3 s)."""
        for _ in range(3):
            self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
            try:
                self.recv(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == mode, 1.3, f"mode {mode}")
                return
            except pytest.fail.Exception:
                continue
        pytest.fail(f"QGC: mode {mode} not shown by a HEARTBEAT after 3 tries of 1.3 s", pytrace=False)

    def hold(self, alt_m: float, tol_m: float, hold_s: float, vehicle_s: float = 60.0) -> float:
        """Until the relative altitude stays within alt_m ± tol_m for hold_s of vehicle time; returns it."""
        start = held = None
        while True:
            self.recv(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 10.0, "GLOBAL_POSITION_INT")
            start = self.t_s if start is None else start
            if abs(self.alt_m - alt_m) <= tol_m:
                held = self.t_s if held is None else held
                if self.t_s - held >= hold_s:
                    assert self.flying(), "QGC's flying rule is false while holding in the air"
                    return self.alt_m
            else:
                held = None
            if self.t_s - start > vehicle_s:
                pytest.fail(f"QGC: {alt_m} ± {tol_m} m not held for {hold_s} s (last {self.alt_m:.2f} m)", False)

    def wait_landed_and_disarmed(self, vehicle_s: float = 120.0) -> None:
        start = self.t_s
        while True:
            m = self.recv(lambda m: m.get_type() in ("HEARTBEAT", "GLOBAL_POSITION_INT"), 10.0, "HEARTBEAT")
            if m.get_type() == "HEARTBEAT" and not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                assert not self.flying()
                return
            if self.t_s - start > vehicle_s:
                pytest.fail(f"QGC: not landed and disarmed within {vehicle_s} s (alt {self.alt_m:.2f} m)", False)

    def ftp(self, opcode: int, session: int = 0, size: int = 0, offset: int = 0, data: bytes = b"", seq: int = 0):
        payload = struct.pack("<HBBBBBBI", seq, session, opcode, size, 0, 0, 0, offset) + data
        self.conn.mav.file_transfer_protocol_send(0, self.sysid, 1, list(payload.ljust(251, b"\0")))
        return self.recv(lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL", 5.0, f"FTP reply to opcode {opcode}")

    def takeoff_button(self, alt_m: float) -> None:
        self.set_mode(GUIDED)
        assert self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        self.recv(
            lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
            1.5,
            "the armed HEARTBEAT within 1.5 s",
        )
        assert not self.flying(), "armed on the ground must not look like flying (QGC hides Takeoff)"
        nan = float("nan")
        assert self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, alt_m) == mavlink.MAV_RESULT_ACCEPTED


def connect(qgc: Qgc) -> dict:
    sysid = qgc.sysid
    found = {}
    qgc.conn.mav.command_long_send(
        sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
    )
    got = {}
    while len(got) < 2:  # the message and the ACK, in either order
        m = qgc.recv(
            lambda m: (
                m.get_type() == "AUTOPILOT_VERSION"
                or (m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE)
            ),
            5.0,
            "AUTOPILOT_VERSION and its COMMAND_ACK",
        )
        got[m.get_type()] = m
    version = got["AUTOPILOT_VERSION"]
    assert got["COMMAND_ACK"].result == mavlink.MAV_RESULT_ACCEPTED
    assert version.flight_sw_version & 0xFF == mavlink.FIRMWARE_VERSION_TYPE_DEV  # else QGC looks for updates
    reply = qgc.ftp(FTP_OPEN_RO, size=len(b"@PARAM/param.pck"), data=b"@PARAM/param.pck")
    body = bytes(reply.payload)
    if body[3] == FTP_NAK:
        assert body[12] == FTP_ERR_NOT_FOUND, "any NAK but FileNotFound costs QGC a retry and a timeout"
        found["params"] = "list"
        qgc.conn.mav.param_request_list_send(sysid, 1)
        names = set()
        while True:
            m = qgc.recv(lambda m: m.get_type() == "PARAM_VALUE", 5.0, "PARAM_VALUE")
            names.add(m.param_id)
            if len(names) == m.param_count:
                break
    else:
        assert body[3] == FTP_ACK
        session, data, offset = body[2], b"", 0
        while True:
            m = qgc.ftp(FTP_BURST_READ, session=session, size=239, offset=offset)
            b = bytes(m.payload)
            if b[3] == FTP_NAK:
                assert b[12] == FTP_ERR_EOF
                break
            size, off = b[4], struct.unpack_from("<I", b, 8)[0]
            data = data[:off] + b[12 : 12 + size]
            offset = off + size
            while not b[6]:  # burst_complete: the rest of the burst comes unasked
                b = bytes(qgc.recv(lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL", 5.0, "FTP burst").payload)
                if b[3] == FTP_NAK:
                    break
                size, off = b[4], struct.unpack_from("<I", b, 8)[0]
                data = data[:off] + b[12 : 12 + size]
                offset = off + size
            if b[3] == FTP_NAK:
                break
        qgc.ftp(FTP_TERMINATE, session=session)
        magic, count = struct.unpack_from("<HH", data)
        assert magic == 0x671B and count > 0
        found["params"] = f"param.pck, {count} parameters, {len(data)} bytes"
    for stream, rate in APM_STREAMS:
        qgc.conn.mav.request_data_stream_send(sysid, 1, stream, rate, 1)
    for mission_type in (0, 1, 2):
        qgc.conn.mav.mission_request_list_send(sysid, 1, mission_type)
        qgc.recv(lambda m, mt=mission_type: m.get_type() == "MISSION_COUNT" and m.mission_type == mt, 5.0, "COUNT")
    return found


def test_qgc_arducopter_buttons(sitl_factory):
    vehicle = sitl_factory(speed=SPEED, connect=False)
    qgc = Qgc(vehicle.urls["gcs"])
    try:
        hb = qgc.recv(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, 30, "HEARTBEAT")
        qgc.sysid = hb.get_srcSystem()
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == mavlink.MAV_TYPE_QUADROTOR
        info = connect(qgc)
        qgc.recv(  # pre-arm checks pass (SYS_STATUS health bit), as QGC shows "Ready To Fly"
            lambda m: (
                m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
            ),
            30.0,
            "pre-arm checks passing",
        )
        # Flight 1: Takeoff button, Change altitude, Pause, RTL.
        qgc.takeoff_button(10.0)
        qgc.hold(10.0, 0.3, 3.0)
        qgc.conn.mav.set_position_target_local_ned_send(
            0, qgc.sysid, 1, mavlink.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8, 0, 0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0
        )
        qgc.hold(15.0, 0.3, 3.0)
        qgc.set_mode(BRAKE)
        paused_at = qgc.alt_m
        qgc.hold(paused_at, 0.5, 5.0)
        qgc.set_mode(RTL)
        qgc.wait_landed_and_disarmed()
        assert abs(qgc.alt_m) < 0.5, f"RTL landed at {qgc.alt_m:.2f} m, not at home"
        # Flight 2: Takeoff button, then the Land button.
        qgc.takeoff_button(10.0)
        qgc.hold(10.0, 0.3, 3.0)
        qgc.set_mode(LAND)
        qgc.wait_landed_and_disarmed()
    finally:
        qgc.conn.close()
    for name, gap in qgc.worst_gap_s.items():
        assert qgc.last[name] is not None, f"{name} never sent"
        assert gap < STREAM_GAP_S, f"{name} missing for {gap:.1f} s: QGC would re-request its streams"
    print(f"\nQGC ArduCopter plugin: parameters by {info['params']}; worst gaps {qgc.worst_gap_s}")
