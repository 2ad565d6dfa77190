"""Issue 4: every command of DESIGN.md section 5 — its COMMAND_ACK and its effect (pymavlink, lockstep)."""

import math
import struct
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from gcs_scripts.client import CommandError
from gcs_scripts.procedures import arm_in_guided, land_and_wait

pytestmark = pytest.mark.sitl

ACCEPTED, DENIED, UNSUPPORTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED


@pytest.fixture(scope="module")
def c(shared_vehicle):
    client = shared_vehicle.client
    client.wait_ready()
    return client


def on_the_ground(c, mode="GUIDED"):
    """Landed and disarmed in ``mode``: the state the ground tests start from, whether or not a test before this
    one left the vehicle so (each test stands alone; in file order this does nothing but the mode)."""
    if c.state.armed:
        c.set_mode("GUIDED")
        land_and_wait(c)
    c.set_mode(mode)
    c.wait(lambda s: s.mode == mode and not s.armed, 3.0, f"disarmed in {mode}")


def in_the_air(c, alt_m):
    """Flying in GUIDED at ``alt_m``: a takeoff from the ground, or a change of altitude, if a test before this one
    did not leave the vehicle so."""
    if not (c.state.armed and c.state.landed == "IN_AIR"):
        on_the_ground(c)
        arm_in_guided(c)
        c.wait(lambda s: s.armed, 2.0, "armed")
        c.takeoff(alt_m)
        c.wait(lambda s: s.landed == "IN_AIR", vehicle_s=30.0, what="takeoff complete (IN_AIR)")
    c.set_mode("GUIDED")
    c.wait(lambda s: s.mode == "GUIDED", 3.0, "mode GUIDED")
    if abs(c.state.alt_m - alt_m) > 0.3:
        c.change_altitude(alt_m)
    c.wait_altitude(alt_m, 0.3, 1.0, vehicle_s=30.0)


def acks_for(c, command, n_expected, wall_s=2.0):
    out = []
    while len(out) < n_expected:
        msg = c.recv(("COMMAND_ACK",), timeout_s=wall_s)
        if msg is None:
            break
        if msg.command == command:
            out.append(msg)
    return out


def test_unknown_command_unsupported(c):
    assert c.command(42424, check=False) == UNSUPPORTED


def test_every_copy_gets_one_ack_addressed_to_sender(c):
    for _ in range(3):
        c.conn.mav.command_long_send(
            c.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0
        )
    acks = acks_for(c, M.MAV_CMD_REQUEST_MESSAGE, 3)
    assert len(acks) == 3
    assert all(a.result == ACCEPTED and a.target_system == 255 and a.target_component == 190 for a in acks)
    assert acks_for(c, M.MAV_CMD_REQUEST_MESSAGE, 1, wall_s=0.5) == []  # no fourth


def test_command_for_another_system_is_ignored(c):
    c.conn.mav.command_long_send(c.sysid + 50, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert acks_for(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, wall_s=0.5) == []
    assert not c.state.armed


def test_request_message_autopilot_version_home_and_streamed(c):
    for mid, name in (
        (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION"),
        (M.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION"),
        (M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, "EXTENDED_SYS_STATE"),
    ):
        n = c.counts.get(name, 0)
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, mid) == ACCEPTED
        assert c.expect(name, n) is not None
    n = c.counts.get("AUTOPILOT_VERSION", 0)
    assert c.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == ACCEPTED
    v = c.expect("AUTOPILOT_VERSION", n)
    assert v is not None and v.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert v.capabilities & M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    assert v.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT  # the mission protocol is served
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 99999, check=False) == DENIED


def test_request_protocol_version_is_a_valid_frame(c):
    raw = []
    c.listeners.append(lambda m: raw.append(m) if m.get_type().startswith("UNKNOWN") else None)
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 300) == ACCEPTED
    c.pump(0.5)
    frames = [m.get_msgbuf() for m in raw if m.get_type() == "UNKNOWN_300"]
    assert frames, "no PROTOCOL_VERSION (id 300) frame received"
    from pymavlink.generator.mavcrc import x25crc

    buf = bytes(frames[0])
    assert buf[0] == 0xFD  # pymavlink keeps the whole frame of a message it has no definition for
    n = buf[1]
    crc = x25crc(buf[1 : 10 + n])
    crc.accumulate(bytes([217]))
    assert struct.unpack("<H", buf[10 + n : 12 + n])[0] == crc.crc
    version, vmin, vmax = struct.unpack("<HHH", buf[10:16])
    assert (version, vmin, vmax) == (200, 100, 200)


def test_set_message_interval_changes_rate(c):
    mid = M.MAVLINK_MSG_ID_VFR_HUD
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / 20.0) == ACCEPTED
    times = []
    while len(times) < 21:
        m = c.recv(("VFR_HUD", "SYSTEM_TIME"), timeout_s=2.0)
        assert m is not None
        if m.get_type() == "VFR_HUD":
            times.append(c.state.time_s)
    span = times[-1] - times[0]
    assert 0.8 <= span <= 1.3  # 20 intervals at 20 Hz of vehicle time
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, -1) == ACCEPTED
    c.pump(0.2)
    assert c.recv(("VFR_HUD",), timeout_s=0.5) is None
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 0) == ACCEPTED  # back to default
    assert c.recv(("VFR_HUD",), timeout_s=2.0) is not None
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, math.nan, 1000, check=False) == DENIED


def test_message_rates_are_per_link(c, shared_vehicle):
    from gcs_scripts.client import VehicleClient

    tcp = VehicleClient(shared_vehicle.urls["tcp"], timeout_s=20.0).connect()
    try:
        assert tcp.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, -1) == ACCEPTED
        tcp.pump(0.3)
        assert tcp.recv(("VFR_HUD",), timeout_s=0.5) is None  # off on the link that asked
        assert c.recv(("VFR_HUD",), timeout_s=2.0) is not None  # still on at its default on ours
    finally:
        tcp.close()


def test_get_message_interval_and_request_data_stream(c):
    n = c.counts.get("MESSAGE_INTERVAL", 0)
    assert c.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) == ACCEPTED
    mi = c.expect("MESSAGE_INTERVAL", n)
    assert mi.message_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT and mi.interval_us == 100_000  # 10 Hz default
    c.conn.mav.request_data_stream_send(c.sysid, 1, M.MAV_DATA_STREAM_EXTRA2, 0, 0)  # stop VFR_HUD
    assert c.catch_up()  # everything sent before the stop read (over TCP none of it is lost: it has to be read)
    assert c.recv(("VFR_HUD",), timeout_s=0.5) is None
    c.conn.mav.request_data_stream_send(c.sysid, 1, M.MAV_DATA_STREAM_EXTRA2, 4, 1)
    assert c.recv(("VFR_HUD",), timeout_s=2.0) is not None


def answer_to_timesync(c, ts1: int, wall_s: float = 2.0):
    """The vehicle's answer (``tc1`` set) to our TIMESYNC request ``ts1``, or None within ``wall_s``."""
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        m = c.recv(("TIMESYNC",), timeout_s=0.2)
        if m is not None and m.tc1 != 0 and m.ts1 == ts1:
            return m
    return None


def test_timesync_ping_ftp_and_mission_protocol_answered(c):
    n = {t: c.counts.get(t, 0) for t in ("PING", "FILE_TRANSFER_PROTOCOL", "MISSION_COUNT", "MISSION_ACK")}
    c.conn.mav.timesync_send(0, 123456789)
    ts = answer_to_timesync(c, 123456789)  # (the vehicle's own requests to a client that speaks TIMESYNC come too)
    assert ts is not None and ts.tc1 > 0
    c.conn.mav.ping_send(42, 7, 0, 0)
    ping = c.expect("PING", n["PING"])
    assert (ping.time_usec, ping.seq, ping.target_system) == (42, 7, 255)
    req = bytearray(251)
    req[0:2] = (5).to_bytes(2, "little")
    req[3] = 3  # ListDirectory, as MAVProxy asks for @PARAM/param.pck
    c.conn.mav.file_transfer_protocol_send(0, c.sysid, 1, list(req))
    ftp = c.expect("FILE_TRANSFER_PROTOCOL", n["FILE_TRANSFER_PROTOCOL"])
    payload = bytes(ftp.payload)
    assert payload[3] == 129 and payload[5] == 3 and int.from_bytes(payload[0:2], "little") == 6  # NAK of our seq
    for mission_type in (0, 1, 2):
        k = c.counts.get("MISSION_COUNT", 0)
        c.conn.mav.mission_request_list_send(c.sysid, 1, mission_type)
        mc = c.expect("MISSION_COUNT", k)
        assert mc.count == 0 and mc.mission_type == mission_type
    c.conn.mav.mission_count_send(c.sysid, 1, 3, 1)  # a geofence upload: not served
    ack = c.expect("MISSION_ACK", n["MISSION_ACK"])
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_UNSUPPORTED, 1)


def test_calibration_rezeroes_baro_when_disarmed(c):
    on_the_ground(c)
    n = len(c.state.texts)
    assert c.command(M.MAV_CMD_PREFLIGHT_CALIBRATION, 0, 0, 1, 0, 0, 0, 0) == ACCEPTED
    c.wait(lambda s: "Baro zeroed" in s.texts[n:], vehicle_s=5.0, what="baro re-zero")
    assert c.command(M.MAV_CMD_PREFLIGHT_CALIBRATION, 1, 0, 0, 0, 0, 0, 0, check=False) == UNSUPPORTED  # gyro


def test_arm_with_bad_param_denied_with_reason(c):
    with pytest.raises(CommandError) as e:
        c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 7)
    assert e.value.result == DENIED and "param1" in e.value.reason


def test_takeoff_nan_uses_tkoff_alt_and_set_mode_and_change_altitude(c):
    on_the_ground(c)
    c.wait_ready()
    assert c.param_set("TKOFF_ALT", 4.0) == 4.0
    c.arm()
    c.wait(lambda s: s.armed, 2.0, "armed")
    c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    c.wait_altitude(4.0, 0.3, 1.0, vehicle_s=30.0)
    c.wait(
        lambda s: s.landed == "IN_AIR", vehicle_s=20.0, what="takeoff complete (IN_AIR)"
    )  # EXTENDED_SYS_STATE at 2 Hz
    # DO_CHANGE_ALTITUDE (relative frame)
    assert c.command(M.MAV_CMD_DO_CHANGE_ALTITUDE, 6.0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT) == ACCEPTED
    c.wait_altitude(6.0, 0.3, 1.0, vehicle_s=30.0)
    with pytest.raises(CommandError):
        c.command(M.MAV_CMD_DO_CHANGE_ALTITUDE, math.inf, M.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    with pytest.raises(CommandError):
        c.command(M.MAV_CMD_DO_CHANGE_ALTITUDE, 1e6, M.MAV_FRAME_GLOBAL_RELATIVE_ALT)


def test_reposition_command_int_amsl_and_relative(c):
    in_the_air(c, 6.0)
    n = c.counts.get("HOME_POSITION", 0)
    c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    home = c.expect("HOME_POSITION", n)
    home_amsl = home.altitude / 1000.0
    c.conn.mav.command_int_send(
        c.sysid, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan, 0, 0, home_amsl + 5.0
    )
    ack = acks_for(c, M.MAV_CMD_DO_REPOSITION, 1)[0]
    assert ack.result == ACCEPTED
    c.wait_altitude(5.0, 0.3, 1.0, vehicle_s=30.0)
    c.conn.mav.command_int_send(
        c.sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan, 0, 0, 7.0
    )
    assert acks_for(c, M.MAV_CMD_DO_REPOSITION, 1)[0].result == ACCEPTED
    c.wait_altitude(7.0, 0.3, 1.0, vehicle_s=30.0)
    c.conn.mav.command_int_send(
        c.sysid, 1, M.MAV_FRAME_BODY_FRD, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan, 0, 0, 7.0
    )
    assert acks_for(c, M.MAV_CMD_DO_REPOSITION, 1)[0].result == DENIED


def test_set_position_target_local_and_global(c):
    in_the_air(c, 7.0)
    mask_z_only = 0b0000_1101_1111_1011  # everything ignored but z
    c.conn.mav.set_position_target_local_ned_send(
        0, c.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask_z_only, 0, 0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    c.wait_altitude(5.0, 0.3, 1.0, vehicle_s=30.0)
    c.conn.mav.set_position_target_global_int_send(
        0, c.sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask_z_only, 0, 0, 6.5, 0, 0, 0, 0, 0, 0, 0, 0
    )
    c.wait_altitude(6.5, 0.3, 1.0, vehicle_s=30.0)
    n = len(c.state.texts)
    c.conn.mav.set_position_target_local_ned_send(
        0, c.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask_z_only, 0, 0, math.nan, 0, 0, 0, 0, 0, 0, 0, 0
    )
    c.wait(lambda s: any("Target" in t for t in s.texts[n:]), 5.0, "refusal text")
    assert c.state.alt_m == pytest.approx(6.5, abs=0.3)


def test_alt_hold_mode_holds_and_guided_only_commands_refused(c):
    in_the_air(c, 6.5)
    c.set_mode("ALT_HOLD")
    c.wait(lambda s: s.mode == "ALT_HOLD", 3.0, "mode ALT_HOLD")
    with pytest.raises(CommandError) as e:
        c.change_altitude(3.0)
    assert "GUIDED" in e.value.reason
    c.wait_altitude(6.5, 0.3, 2.0, vehicle_s=10.0)
    with pytest.raises(CommandError):
        c.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 77)  # unknown mode
    with pytest.raises(CommandError):
        c.disarm()  # in the air, not forced
    with pytest.raises(CommandError):
        c.command(M.MAV_CMD_PREFLIGHT_CALIBRATION, 0, 0, 1, 0, 0, 0, 0)  # armed
    with pytest.raises(CommandError):
        c.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)  # armed


def test_land_command_lands_and_disarms(c):
    in_the_air(c, 6.5)
    c.set_mode("GUIDED")
    assert c.command(M.MAV_CMD_NAV_LAND) == ACCEPTED
    c.wait(lambda s: s.mode == "LAND", 3.0, "mode LAND")
    c.wait_landed(vehicle_s=60.0)
    assert c.state.true_alt_m == pytest.approx(0.0, abs=0.05)


def test_force_arm_and_disarm(c):
    on_the_ground(c)
    c.arm(force=True)
    c.wait(lambda s: s.armed, 2.0, "armed")
    c.disarm(force=True)
    c.wait(lambda s: not s.armed, 2.0, "disarmed")


def test_reboot_when_disarmed(c, shared_vehicle):
    from gcs_scripts.client import VehicleClient

    on_the_ground(c)
    assert c.param_set("TKOFF_ALT", 4.0) == 4.0  # persisted before the reboot, read back after it
    # Over UDP: its port stays bound across the reboot, so it hears the boot's texts (a TCP client reconnects after).
    udp = VehicleClient(shared_vehicle.urls["gcs"], timeout_s=20.0).connect()
    try:
        n = len(udp.state.texts)
        assert udp.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == ACCEPTED
        # After the reboot the baro is zeroed again and the parameters persisted before it are back.
        udp.wait(lambda s: "Baro zeroed" in s.texts[n:], vehicle_s=10.0, what="reboot", wall_s=20.0)
    finally:
        udp.close()
    assert c.param_get("TKOFF_ALT") == 4.0  # the fixture's TCP client has connected again


def test_takeoff_command_int_with_amsl_frame(c):
    on_the_ground(c)
    c.wait_ready()
    n = c.counts.get("HOME_POSITION", 0)
    c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    home_amsl = c.expect("HOME_POSITION", n).altitude / 1000.0
    c.arm()
    c.conn.mav.command_int_send(
        c.sysid, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, math.nan, 0, 0, home_amsl + 3.0
    )
    assert acks_for(c, M.MAV_CMD_NAV_TAKEOFF, 1)[0].result == ACCEPTED
    c.wait_altitude(3.0, 0.3, 1.0, vehicle_s=30.0)  # 3 m above home, not 3 m above sea level
    c.land()
    c.wait_landed(vehicle_s=60.0)
