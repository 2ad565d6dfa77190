"""The inbound router without sockets: every message packed by a ground station's codec (sysid 255, compid 190),
parsed back, handed to the service as received on fake link ``a``; what the links got is parsed again.

Here: the Command Protocol's answers (one COMMAND_ACK per copy, to the sender; the reason as a STATUSTEXT),
addressing and our own echo, legacy SET_MODE, REQUEST_DATA_STREAM, the position targets, GCS presence and the
GCS heartbeat-loss failsafe on a fake wall clock, and the parameter messages. The smaller services (missions,
TIMESYNC, PING, signing) are in test_gcs_messages.py, MAVLink FTP in test_ftp.py.
"""

import math

import pytest

from autopilot.core.flight import Failsafe, FlightState, Mode, Severity
from autopilot.core.params import ParamSet
from autopilot.shell.streams import DATA_STREAM_GROUPS, DEFAULT_RATES_HZ
from autopilot.wire.dialect import MAV, codec

from .shell_rig import ACCEPTED, COMPID, DENIED, GCS_COMP, GCS_SYS, SYSID, Rig, of_type, statustexts, texts

pytestmark = pytest.mark.unit

ARM = MAV.MAV_CMD_COMPONENT_ARM_DISARM
CUSTOM = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
Z_ONLY = 0b0000_1101_1111_1011  # every field ignored but z (POSITION_TARGET_TYPEMASK)
Z_IGNORED = 0b0000_1101_1111_1111
NAN = math.nan


def acks(msgs):
    return [(m.command, m.result, m.target_system, m.target_component) for m in of_type(msgs, "COMMAND_ACK")]


# -- Command Protocol ----------------------------------------------------------------------------------
def test_command_long_gets_one_ack_addressed_to_the_sender_on_its_link():
    rig = Rig().ready()
    rig.b.take()
    got = rig.command_long(ARM, 1)
    assert acks(got) == [(ARM, ACCEPTED, GCS_SYS, GCS_COMP)] and got[0].get_srcSystem() == SYSID
    assert rig.core.armed
    assert of_type(rig.b.take(), "COMMAND_ACK") == []


def test_every_copy_of_a_command_is_answered():
    rig = Rig().ready()
    msg = rig.gcs_mav.command_long_encode(SYSID, COMPID, MAV.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0)
    got = [rig.send(msg) for _ in range(3)]
    assert [acks(g) for g in got] == [[(MAV.MAV_CMD_REQUEST_MESSAGE, ACCEPTED, GCS_SYS, GCS_COMP)]] * 3
    assert [len(of_type(g, "HOME_POSITION")) for g in got] == [1, 1, 1]


def test_a_refusal_is_acked_and_its_reason_goes_to_every_link_as_statustext():
    rig = Rig()
    rig.run_for(0.2)
    rig.b.take()
    got = rig.command_long(ARM, 1)
    assert [m.get_type() for m in got] == ["COMMAND_ACK", "STATUSTEXT"]
    assert acks(got) == [(ARM, DENIED, GCS_SYS, GCS_COMP)]
    assert statustexts(got) == [(Severity.WARNING, "PreArm: baro not zeroed yet")]
    assert statustexts(rig.b.take()) == [(Severity.WARNING, "PreArm: baro not zeroed yet")]
    assert not rig.core.armed


def test_an_accepted_command_sends_no_text():
    rig = Rig().armed()
    got = rig.command_long(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 4.0)
    assert acks(got) == [(MAV.MAV_CMD_NAV_TAKEOFF, ACCEPTED, GCS_SYS, GCS_COMP)] and texts(got) == []
    assert rig.core.state == FlightState.TAKEOFF and rig.core.target_alt_m == 4.0


def test_command_int_amsl_takeoff_acked_and_converted_by_home():
    rig = Rig().armed()
    got = rig.command_int(MAV.MAV_CMD_NAV_TAKEOFF, MAV.MAV_FRAME_GLOBAL_INT, z=rig.core.home_amsl_m + 3.0)
    assert acks(got) == [(MAV.MAV_CMD_NAV_TAKEOFF, ACCEPTED, GCS_SYS, GCS_COMP)]
    assert rig.core.target_alt_m == pytest.approx(3.0, abs=1e-3)  # z is a float32 on the wire


def test_command_int_refusal_reason():
    rig = Rig().flying()
    frame = MAV.MAV_FRAME_BODY_FRD
    got = rig.command_int(MAV.MAV_CMD_DO_REPOSITION, frame, -1, 0, 0, NAN, z=5.0)
    assert acks(got) == [(MAV.MAV_CMD_DO_REPOSITION, DENIED, GCS_SYS, GCS_COMP)]
    assert texts(got) == [f"Reposition: frame {frame} not supported for altitude"]
    assert rig.core.target_alt_m == 3.0


def test_unknown_command_acked_unsupported_without_text():
    got = Rig().command_long(42424)
    assert acks(got) == [(42424, MAV.MAV_RESULT_UNSUPPORTED, GCS_SYS, GCS_COMP)] and texts(got) == []


@pytest.mark.parametrize("target", [(SYSID + 50, COMPID), (SYSID, 50)])
def test_a_command_for_another_system_or_component_is_ignored(target):
    rig = Rig().ready()
    rig.b.take()
    assert rig.command_long(ARM, 1, target=target) == [] and rig.b.take() == []
    assert not rig.core.armed


def test_a_broadcast_command_is_ours():
    rig = Rig().ready()
    assert acks(rig.command_long(ARM, 1, target=(0, 0))) == [(ARM, ACCEPTED, GCS_SYS, GCS_COMP)]
    assert rig.core.armed


def test_our_own_echo_is_ignored_but_another_component_of_ours_is_heard():
    rig = Rig().ready()
    msg = rig.mav.command_long_encode(SYSID, COMPID, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert rig.send(msg, mav=codec(SYSID, COMPID)) == [] and not rig.core.armed
    companion = codec(SYSID, MAV.MAV_COMP_ID_ONBOARD_COMPUTER)
    got = rig.send(companion.command_long_encode(SYSID, COMPID, ARM, 0, 1, 0, 0, 0, 0, 0, 0), mav=companion)
    assert acks(got) == [(ARM, ACCEPTED, SYSID, MAV.MAV_COMP_ID_ONBOARD_COMPUTER)] and rig.core.armed


# -- SET_MODE (legacy) ---------------------------------------------------------------------------------
def test_set_mode_answered_by_an_ack_for_do_set_mode():
    rig = Rig().flying()
    got = rig.send(rig.gcs_mav.set_mode_encode(SYSID, CUSTOM, Mode.ALT_HOLD))
    assert acks(got) == [(MAV.MAV_CMD_DO_SET_MODE, ACCEPTED, GCS_SYS, GCS_COMP)] and texts(got) == []
    assert rig.core.mode == Mode.ALT_HOLD


def test_set_mode_unknown_mode_denied_with_reason():
    rig = Rig().ready()
    got = rig.send(rig.gcs_mav.set_mode_encode(SYSID, CUSTOM, 77))
    assert acks(got) == [(MAV.MAV_CMD_DO_SET_MODE, DENIED, GCS_SYS, GCS_COMP)]
    assert texts(got) == ["unknown mode 77"]
    assert rig.core.mode == Mode.GUIDED


def test_set_mode_without_the_custom_flag_only_explained():
    rig = Rig().ready()
    got = rig.send(rig.gcs_mav.set_mode_encode(SYSID, 0, Mode.ALT_HOLD))
    assert acks(got) == [] and statustexts(got) == [(Severity.WARNING, "Mode: only custom modes are supported")]
    assert rig.core.mode == Mode.GUIDED


@pytest.mark.parametrize("target", [SYSID + 1, 0])
def test_set_mode_for_another_system_or_broadcast_is_ignored(target):
    rig = Rig().ready()
    assert rig.send(rig.gcs_mav.set_mode_encode(target, CUSTOM, Mode.ALT_HOLD)) == []
    assert rig.core.mode == Mode.GUIDED


# -- REQUEST_DATA_STREAM -------------------------------------------------------------------------------
def data_stream(rig, stream_id, rate_hz, start, target=(SYSID, COMPID)):
    return rig.send(rig.gcs_mav.request_data_stream_encode(*target, stream_id, rate_hz, start))


def test_request_data_stream_sets_the_group_on_the_links_own_table():
    rig = Rig()
    assert data_stream(rig, MAV.MAV_DATA_STREAM_EXTRA2, 0, 0) == []  # no answer but the effect
    assert rig.streamed(1.0, "VFR_HUD") == (0, 4)
    data_stream(rig, MAV.MAV_DATA_STREAM_EXTRA2, 10, 1)
    assert rig.streamed(1.0, "VFR_HUD") == (10, 4)
    assert rig.b.streams is rig.streams.default and rig.streams.default.rates_hz == DEFAULT_RATES_HZ


def test_request_data_stream_all_sets_every_group():
    rig = Rig()
    data_stream(rig, MAV.MAV_DATA_STREAM_ALL, 1, 1)
    grouped = {name for group in DATA_STREAM_GROUPS.values() for name in group}
    rates = rig.a.streams.rates_hz
    assert {name: rates[name] for name in grouped} == {name: 1.0 for name in grouped}
    assert all(rates[name] == DEFAULT_RATES_HZ[name] for name in DEFAULT_RATES_HZ if name not in grouped)
    data_stream(rig, MAV.MAV_DATA_STREAM_ALL, 1, 0)
    assert {name: rig.a.streams.rates_hz[name] for name in grouped} == {name: 0.0 for name in grouped}


def test_request_data_stream_for_another_system_is_ignored():
    rig = Rig()
    data_stream(rig, MAV.MAV_DATA_STREAM_EXTRA2, 0, 0, target=(SYSID + 1, 0))
    assert rig.streamed(1.0, "VFR_HUD") == (4, 4)


# -- SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT -----------------------------------------------------
def local_target(rig, frame, z, mask=Z_ONLY):
    return rig.send(rig.gcs_mav.set_position_target_local_ned_encode(0, SYSID, COMPID, frame, mask, 0, 0, z, *[0] * 8))


def global_target(rig, frame, alt, mask=Z_ONLY):
    return rig.send(
        rig.gcs_mav.set_position_target_global_int_encode(0, SYSID, COMPID, frame, mask, 0, 0, alt, *[0] * 8)
    )


def test_local_ned_target_is_an_altitude_above_home():
    rig = Rig().flying()
    assert local_target(rig, MAV.MAV_FRAME_LOCAL_NED, -5.0) == []
    assert rig.core.target_alt_m == 5.0


def test_local_offset_ned_target_is_relative_to_the_estimate():
    rig = Rig().flying()
    est_alt = rig.core.estimate.alt_m
    local_target(rig, MAV.MAV_FRAME_LOCAL_OFFSET_NED, -1.5)
    assert rig.core.target_alt_m == pytest.approx(est_alt + 1.5, abs=1e-9) and est_alt != 3.0


def test_target_with_z_ignored_changes_nothing():
    rig = Rig().flying()
    assert local_target(rig, MAV.MAV_FRAME_LOCAL_NED, -5.0, mask=Z_IGNORED) == []
    assert global_target(rig, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 6.0, mask=Z_IGNORED) == []
    assert rig.core.target_alt_m == 3.0


@pytest.mark.parametrize(
    "frame, z, text",
    [
        (MAV.MAV_FRAME_LOCAL_NED, NAN, "Target: frame or z not usable"),
        (MAV.MAV_FRAME_BODY_FRD, -5.0, "Target: frame or z not usable"),
        (MAV.MAV_FRAME_LOCAL_NED, -1e6, "Target: altitude 1000000.0 m outside (0, 120] m"),
    ],
)
def test_local_target_refusals_explained(frame, z, text):
    rig = Rig().flying()
    got = local_target(rig, frame, z)
    assert statustexts(got) == [(Severity.WARNING, text)]
    assert rig.core.target_alt_m == 3.0


def test_target_needs_guided():
    rig = Rig().flying()
    assert rig.core.set_mode(Mode.ALT_HOLD).ok
    held = rig.core.target_alt_m
    assert texts(local_target(rig, MAV.MAV_FRAME_LOCAL_NED, -5.0)) == ["Target: needs GUIDED"]
    rig.wall_s += 1.5  # the same text again only after the rate limit
    assert texts(global_target(rig, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 6.0)) == ["Target: needs GUIDED"]
    assert rig.core.target_alt_m == held and rig.core.mode == Mode.ALT_HOLD


def test_target_refusal_text_is_rate_limited_on_the_wall_clock():
    rig = Rig().flying()
    assert texts(local_target(rig, MAV.MAV_FRAME_LOCAL_NED, NAN)) == ["Target: frame or z not usable"]
    rig.wall_s += 0.5
    assert texts(local_target(rig, MAV.MAV_FRAME_LOCAL_NED, NAN)) == []
    rig.wall_s += 0.6
    assert texts(local_target(rig, MAV.MAV_FRAME_LOCAL_NED, NAN)) == ["Target: frame or z not usable"]


def test_global_target_relative_and_amsl_frames():
    rig = Rig().flying()
    assert global_target(rig, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 6.5) == []
    assert rig.core.target_alt_m == 6.5
    assert global_target(rig, MAV.MAV_FRAME_GLOBAL_INT, rig.core.home_amsl_m + 4.0) == []
    assert rig.core.target_alt_m == pytest.approx(4.0, abs=1e-3)  # alt is a float32 on the wire


@pytest.mark.parametrize(
    "frame, alt, text",
    [
        (MAV.MAV_FRAME_BODY_FRD, 5.0, f"Target: frame {MAV.MAV_FRAME_BODY_FRD} unsupported"),
        (MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, NAN, "Target: altitude not finite"),
    ],
)
def test_global_target_refusals_explained(frame, alt, text):
    rig = Rig().flying()
    assert texts(global_target(rig, frame, alt)) == [text]
    assert rig.core.target_alt_m == 3.0


def test_global_amsl_target_before_home_is_known_explained():
    rig = Rig()
    assert texts(global_target(rig, MAV.MAV_FRAME_GLOBAL_INT, 500.0)) == ["Target: home altitude not known"]


def test_target_on_the_ground_explained():
    rig = Rig().armed()
    assert texts(local_target(rig, MAV.MAV_FRAME_LOCAL_NED, -5.0)) == [
        "Target: altitude change needs the vehicle in the air"
    ]
    assert rig.core.state == FlightState.ON_GROUND and rig.core.target_alt_m == 0.0


# -- GCS presence and the heartbeat-loss failsafe ----------------------------------------------------
def gcs_heartbeat(rig, at_wall_s, mav_type=MAV.MAV_TYPE_GCS):
    rig.wall_s = at_wall_s
    assert rig.send(rig.gcs_mav.heartbeat_encode(mav_type, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)) == []


def check_at(rig, wall_s):
    rig.wall_s = wall_s
    rig.presence.check_link()


def test_no_failsafe_before_a_gcs_has_been_heard():
    rig = Rig(ParamSet({"FS_GCS_ENABLE": 1})).flying()
    gcs_heartbeat(rig, 1.0, mav_type=MAV.MAV_TYPE_QUADROTOR)  # another vehicle, not a ground station
    check_at(rig, 1000.0)
    assert rig.core.failsafes == Failsafe.NONE and rig.gcs_lost_calls == 0 and rig.core.mode == Mode.GUIDED


def test_fs_gcs_enable_0_does_nothing_on_loss():
    rig = Rig(ParamSet({"FS_GCS_ENABLE": 0})).flying()
    gcs_heartbeat(rig, 10.0)
    check_at(rig, 100.0)
    assert rig.core.failsafes == Failsafe.NONE and rig.gcs_lost_calls == 0
    assert rig.core.mode == Mode.GUIDED and rig.core.armed


def test_fs_gcs_land_after_the_timeout_from_the_last_heartbeat_then_regained():
    rig = Rig(ParamSet({"FS_GCS_ENABLE": 5, "FS_GCS_TIMEOUT": 5.0})).flying()
    gcs_heartbeat(rig, 10.0)
    check_at(rig, 14.9)  # timed from the heartbeat's wall time
    assert rig.core.failsafes == Failsafe.NONE and rig.gcs_lost_calls == 0
    check_at(rig, 15.1)
    assert rig.core.failsafes == Failsafe.GCS and rig.gcs_lost_calls == 1
    assert rig.core.mode == Mode.LAND and rig.core.state == FlightState.LANDING
    assert "GCS lost: LAND" in [t for _, t in rig.core.drain_events()]
    check_at(rig, 16.0)
    assert rig.gcs_lost_calls == 1  # reported once
    gcs_heartbeat(rig, 17.0)
    check_at(rig, 17.0)
    assert rig.core.failsafes == Failsafe.NONE and "GCS regained" in [t for _, t in rig.core.drain_events()]
    check_at(rig, 22.5)
    assert rig.core.failsafes == Failsafe.GCS and rig.gcs_lost_calls == 2


def test_fs_gcs_rtl_switches_to_rtl():
    rig = Rig(ParamSet({"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2.0})).flying()
    gcs_heartbeat(rig, 0.0)
    check_at(rig, 2.5)
    assert rig.core.failsafes == Failsafe.GCS and rig.gcs_lost_calls == 1
    assert rig.core.mode == Mode.RTL and rig.core.armed
    assert "GCS lost: RTL" in [t for _, t in rig.core.drain_events()]


def test_fs_gcs_on_the_ground_disarms():
    rig = Rig(ParamSet({"FS_GCS_ENABLE": 1})).armed()
    gcs_heartbeat(rig, 0.0)
    check_at(rig, 6.0)
    assert rig.core.failsafes == Failsafe.GCS and not rig.core.armed and rig.gcs_lost_calls == 1


# -- parameter messages --------------------------------------------------------------------------------
def test_param_request_read_answered_with_param_value_on_the_link():
    rig = Rig()
    rig.b.take()
    got = rig.send(rig.gcs_mav.param_request_read_encode(SYSID, COMPID, b"ALT_KP", -1))
    assert [(m.param_id, m.param_value) for m in of_type(got, "PARAM_VALUE")] == [("ALT_KP", 0.5)]
    assert rig.b.take() == []


def test_param_set_applied_and_broadcast_to_every_link():
    rig = Rig()
    rig.b.take()
    got = rig.send(rig.gcs_mav.param_set_encode(SYSID, COMPID, b"TKOFF_ALT", 4.0, MAV.MAV_PARAM_TYPE_REAL32))
    for msgs in (got, rig.b.take()):
        assert [(m.param_id, m.param_value) for m in of_type(msgs, "PARAM_VALUE")] == [("TKOFF_ALT", 4.0)]
    assert rig.params["TKOFF_ALT"] == 4.0


def test_param_request_list_downloads_on_the_requesting_link():
    rig = Rig()
    assert rig.send(rig.gcs_mav.param_request_list_encode(SYSID, COMPID)) == []  # paced by poll
    rig.param_service.poll(1000)
    got = of_type(rig.a.take(), "PARAM_VALUE")
    assert [m.param_index for m in got] == list(range(got[0].param_count))
    assert of_type(rig.b.take(), "PARAM_VALUE") == []
