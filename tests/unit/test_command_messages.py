"""CommandHandler's message commands without sockets: message intervals per link (MAVLink "Message Interval"
service), messages asked for (REQUEST_MESSAGE and the older requests), and PROTOCOL_VERSION framed by hand.
What each answer carries is read back from the fake links as a ground station would parse it.
"""

import math
import struct

import pytest
from pymavlink.generator.mavcrc import x25crc

from autopilot.core.flight import FlightState
from autopilot.shell.commands import PROTOCOL_VERSION_ID
from autopilot.wire.dialect import MAV

from .shell_rig import ACCEPTED, COMPID, DENIED, RATE_HZ, SYSID, Rig, of_type

pytestmark = pytest.mark.unit

SET_INTERVAL = MAV.MAV_CMD_SET_MESSAGE_INTERVAL
GET_INTERVAL = MAV.MAV_CMD_GET_MESSAGE_INTERVAL
REQUEST = MAV.MAV_CMD_REQUEST_MESSAGE
VFR_HUD = MAV.MAVLINK_MSG_ID_VFR_HUD


# -- SET_MESSAGE_INTERVAL ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "mid, reason",
    [
        (MAV.MAVLINK_MSG_ID_HEARTBEAT, "Interval: message 0 is not streamed"),
        (99999, "Interval: message 99999 is not streamed"),
        (math.nan, "Interval: parameters must be finite"),
    ],
)
def test_set_interval_of_a_message_not_streamed_denied(mid, reason):
    rig = Rig()
    assert rig.command(SET_INTERVAL, mid, 100_000, link=rig.a) == (DENIED, reason)
    assert rig.a.streams is rig.streams.default  # nothing split off


def test_set_interval_applies_to_the_requesting_link_only():
    rig = Rig()
    assert rig.streamed(1.0, "VFR_HUD") == (4, 4)  # the 4 Hz default on both
    assert rig.command(SET_INTERVAL, VFR_HUD, 50_000, link=rig.a) == (ACCEPTED, "")
    assert rig.a.streams.rates_hz["VFR_HUD"] == 20.0
    assert rig.b.streams is rig.streams.default and rig.streams.default.rates_hz["VFR_HUD"] == 4.0
    assert rig.streamed(1.0, "VFR_HUD") == (20, 4)
    assert rig.command(SET_INTERVAL, VFR_HUD, -1, link=rig.a) == (ACCEPTED, "")
    assert rig.streamed(1.0, "VFR_HUD") == (0, 4)
    assert rig.command(SET_INTERVAL, VFR_HUD, 0, link=rig.a) == (ACCEPTED, "")  # back to the default
    assert rig.a.streams.rates_hz["VFR_HUD"] == 4.0
    assert rig.streamed(1.0, "VFR_HUD") == (4, 4)


def test_set_interval_faster_than_the_control_rate_is_capped():
    rig = Rig()
    assert rig.command(SET_INTERVAL, VFR_HUD, 1000, link=rig.a) == (ACCEPTED, "")
    assert rig.a.streams.rates_hz["VFR_HUD"] == RATE_HZ


def test_scripted_set_interval_applies_to_every_link():
    rig = Rig()
    assert rig.command(SET_INTERVAL, MAV.MAVLINK_MSG_ID_ALTITUDE, -1, link=rig.a) == (ACCEPTED, "")
    assert rig.a.streams is not rig.b.streams
    assert rig.command(SET_INTERVAL, VFR_HUD, 500_000, link=None) == (ACCEPTED, "")
    assert rig.a.streams.rates_hz["VFR_HUD"] == 2.0 and rig.b.streams.rates_hz["VFR_HUD"] == 2.0
    assert rig.a.streams.rates_hz["ALTITUDE"] == 0.0 and rig.b.streams.rates_hz["ALTITUDE"] == 10.0
    assert rig.streamed(1.0, "VFR_HUD") == (2, 2)


# -- GET_MESSAGE_INTERVAL ----------------------------------------------------------------------------
def test_get_interval_answers_message_interval_on_the_requesting_link():
    rig = Rig()
    mid = MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    assert rig.command(GET_INTERVAL, mid, link=rig.a) == (ACCEPTED, "")
    [mi] = of_type(rig.a.take(), "MESSAGE_INTERVAL")
    assert (mi.message_id, mi.interval_us) == (mid, 100_000)  # the 10 Hz default
    assert (mi.get_srcSystem(), mi.get_srcComponent()) == (SYSID, COMPID)
    assert rig.b.take() == []


def test_get_interval_reads_the_links_own_table():
    rig = Rig()
    assert rig.command(SET_INTERVAL, VFR_HUD, 50_000, link=rig.a) == (ACCEPTED, "")
    for link, interval in ((rig.a, 50_000), (rig.b, 250_000)):
        link.take()
        assert rig.command(GET_INTERVAL, VFR_HUD, link=link) == (ACCEPTED, "")
        assert [m.interval_us for m in of_type(link.take(), "MESSAGE_INTERVAL")] == [interval]


def test_get_interval_of_a_stream_switched_off_is_minus_one():
    rig = Rig()
    mid = MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION  # available on request, not streamed by default
    assert rig.command(GET_INTERVAL, mid, link=rig.a) == (ACCEPTED, "")
    assert [m.interval_us for m in of_type(rig.a.take(), "MESSAGE_INTERVAL")] == [-1]


def test_get_interval_of_a_message_never_sent_is_not_available():
    # MESSAGE_INTERVAL.interval_us (common.xml): -1 the stream is disabled, 0 it is not available.
    rig = Rig()
    mid = MAV.MAVLINK_MSG_ID_ATTITUDE_QUATERNION  # a known message this vehicle never sends
    assert rig.command(GET_INTERVAL, mid, link=rig.a) == (ACCEPTED, "")
    assert [m.interval_us for m in of_type(rig.a.take(), "MESSAGE_INTERVAL")] == [0]


@pytest.mark.parametrize("mid", [99999, math.nan])
def test_get_interval_of_an_unknown_message_denied(mid):
    rig = Rig()
    assert rig.command(GET_INTERVAL, mid, link=rig.a) == (DENIED, "Interval: unknown message")
    assert rig.a.take() == []


# -- REQUEST_MESSAGE ---------------------------------------------------------------------------------
def test_request_message_builds_the_message_from_the_vehicle_now():
    rig = Rig().flying(3.0)
    assert rig.command(REQUEST, MAV.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, link=rig.a) == (ACCEPTED, "")
    assert [m.landed_state for m in of_type(rig.a.take(), "EXTENDED_SYS_STATE")] == [FlightState.IN_AIR]
    assert rig.command(REQUEST, MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, link=rig.a) == (ACCEPTED, "")
    [pos] = of_type(rig.a.take(), "GLOBAL_POSITION_INT")
    assert pos.relative_alt == pytest.approx(rig.core.estimate.alt_m * 1000.0, abs=1.0)
    assert pos.time_boot_ms == int(round(rig.core.time_s * 1000))
    assert rig.b.take() == []


def test_request_message_scripted_answers_every_link():
    rig = Rig().ready()
    assert rig.command(REQUEST, MAV.MAVLINK_MSG_ID_HOME_POSITION, link=None) == (ACCEPTED, "")
    for link in rig.links:
        assert len(of_type(link.take(), "HOME_POSITION")) == 1


@pytest.mark.parametrize(
    "mid, reason",
    [
        (99999, "Request: message 99999 not available"),
        (MAV.MAVLINK_MSG_ID_PARAM_VALUE, f"Request: message {MAV.MAVLINK_MSG_ID_PARAM_VALUE} not available"),
        (MAV.MAVLINK_MSG_ID_SIM_STATE, f"Request: message {MAV.MAVLINK_MSG_ID_SIM_STATE} not available"),
        (math.nan, "Request: message id must be finite"),
    ],
)
def test_request_message_not_available_denied(mid, reason):
    rig = Rig().ready()
    assert rig.command(REQUEST, mid, link=rig.a) == (DENIED, reason)
    assert rig.a.take() == []


def check_protocol_version(rig, msgs):
    [pv] = of_type(msgs, f"UNKNOWN_{PROTOCOL_VERSION_ID}")
    buf = bytes(pv.get_msgbuf())
    n = buf[1]
    assert buf[0] == 0xFD and buf[5:10] == bytes((SYSID, COMPID, 0x2C, 0x01, 0x00))  # ids, msgid 300
    crc = x25crc(buf[1 : 10 + n])
    crc.accumulate(bytes([217]))  # CRC_EXTRA of PROTOCOL_VERSION
    assert struct.unpack("<H", buf[10 + n : 12 + n])[0] == crc.crc
    assert struct.unpack("<HHH", buf[10:16]) == (200, 100, 200)
    return buf[4]


def test_request_message_300_answers_protocol_version_framed_by_hand():
    rig = Rig()
    seq = rig.mav.seq
    assert rig.command(REQUEST, PROTOCOL_VERSION_ID, link=rig.a) == (ACCEPTED, "")
    assert check_protocol_version(rig, rig.a.take()) == seq
    assert rig.mav.seq == (seq + 1) % 256  # counted like every frame
    assert rig.b.take() == []


def test_request_protocol_version_command():
    rig = Rig()
    assert rig.command(MAV.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1, link=rig.b) == (ACCEPTED, "")
    check_protocol_version(rig, rig.b.take())
    assert rig.a.take() == []


# -- the older requests ------------------------------------------------------------------------------
def test_request_capabilities_answers_autopilot_version():
    rig = Rig()
    assert rig.command(MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1, link=rig.a) == (ACCEPTED, "")
    [version] = of_type(rig.a.take(), "AUTOPILOT_VERSION")
    assert version.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert version.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    assert not version.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT  # the rig's Builder serves none
    assert version.uid & 0xFF == SYSID


@pytest.mark.parametrize("p1", [0, 2, math.nan])
def test_request_capabilities_other_values_ack_only(p1):
    rig = Rig()
    assert rig.command(MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, p1, link=rig.a) == (ACCEPTED, "")
    assert rig.a.take() == []


def test_get_home_position_answers_home_amsl():
    rig = Rig().ready()
    assert rig.command(MAV.MAV_CMD_GET_HOME_POSITION, link=rig.a) == (ACCEPTED, "")
    [home] = of_type(rig.a.take(), "HOME_POSITION")
    assert home.altitude == int(round(rig.core.home_amsl_m * 1000.0))
    assert home.altitude == pytest.approx(488_000, abs=1000)


def test_get_interval_of_the_heartbeat_is_its_scheduled_rate():
    rig = Rig()
    assert rig.command(GET_INTERVAL, MAV.MAVLINK_MSG_ID_HEARTBEAT, link=rig.a) == (ACCEPTED, "")
    assert [m.interval_us for m in of_type(rig.a.take(), "MESSAGE_INTERVAL")] == [1_000_000]
