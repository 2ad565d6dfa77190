"""The mission protocol without sockets: clear, the current item (MISSION_SET_CURRENT and
MAV_CMD_DO_SET_MISSION_CURRENT), MISSION_CURRENT on a change and streamed, and signed extended frames (the
helpers: ``mission_rig``)."""

import struct

import pytest

from autopilot.core.mission import MissionState
from autopilot.wire.dialect import MAV, codec

from .mission_rig import SIX, R, acks, auto_with_six, items_of, payload, raw, upload, with_six
from .shell_rig import COMPID, GCS_COMP, GCS_SYS, SYSID, Rig, of_type, texts

pytestmark = pytest.mark.unit


def test_clear_in_auto_is_denied_with_the_reason_and_the_mission_kept():
    rig = auto_with_six()
    old = rig.core.mission
    assert acks(rig.send(rig.gcs_mav.mission_clear_all_encode(SYSID, COMPID, 0))) == [R.MAV_MISSION_DENIED]
    got = rig.send(rig.gcs_mav.mission_count_encode(SYSID, COMPID, 0, 0))
    assert acks(got) == [R.MAV_MISSION_DENIED]
    assert rig.core.mission is old and texts(got) == ["Mission: cannot clear in AUTO"]
    # A new mission may replace it in flight (ArduPilot allows uploads in AUTO).
    assert acks(upload(rig, items_of(SIX[1:]))) == [R.MAV_MISSION_ACCEPTED] and rig.core.mission.total == 5


def test_clear_outside_auto_accepted():
    rig = with_six()
    got = rig.send(rig.gcs_mav.mission_clear_all_encode(SYSID, COMPID, 0))
    assert [(m.type, m.target_system, m.target_component) for m in of_type(got, "MISSION_ACK")] == [
        (R.MAV_MISSION_ACCEPTED, GCS_SYS, GCS_COMP)
    ]
    assert rig.core.mission.count == 0


# -- current item, MISSION_CURRENT and MISSION_ITEM_REACHED ----------------------------------------------------
def current_of(frames):
    """(seq, total, mission_state, mission_mode, mission_id) of each MISSION_CURRENT frame."""
    out = []
    for buf in frames:
        if buf[7] | (buf[8] << 8) | (buf[9] << 16) == MAV.MAVLINK_MSG_ID_MISSION_CURRENT:
            seq, total, state, mode, mission_id = struct.unpack_from("<HHBBI", payload(buf, 18))
            out.append((seq, total, state, mode, mission_id))
    return out


def test_mission_current_goes_to_every_link_at_once_on_a_change_and_idle_ticks_send_nothing():
    rig = Rig()
    rig.missions.notify()
    assert rig.a.frames == rig.b.frames == []  # nothing changed since the service started
    with_six(rig)
    rig.a.take(), rig.b.take()
    rig.missions.notify()
    opaque = rig.core.mission.opaque_id
    for link in rig.links:
        assert current_of(link.frames) == [(1, 6, MissionState.NOT_STARTED, 2, opaque)]
        link.take()
    rig.missions.notify()
    assert rig.a.frames == [] and rig.b.frames == []


def test_mission_current_is_streamed_with_the_mission_id():
    rig = with_six()
    for link in rig.links:
        link.take()
    rig.streamed(0.0, "MISSION_CURRENT")
    frames = []
    for _ in range(int(2.0 * 100)):
        rig.downlink.run(rig.downlink_k / 100.0)
        rig.downlink_k += 1
    frames = rig.a.frames
    got = current_of(frames)
    assert len(got) == 2 and got[0] == (1, 6, MissionState.NOT_STARTED, 2, rig.core.mission.opaque_id)


def test_set_current_answers_with_mission_current_and_a_refusal_with_a_text():
    rig = with_six()
    rig.missions.notify()
    rig.a.take()
    raw(rig, rig.gcs_mav.mission_set_current_encode(SYSID, COMPID, 4))
    assert current_of(rig.a.frames) == [(4, 6, MissionState.NOT_STARTED, 2, rig.core.mission.opaque_id)]
    raw(rig, rig.gcs_mav.mission_set_current_encode(SYSID, COMPID, 4))  # unchanged: answered all the same
    assert len(current_of(rig.a.frames)) == 1
    raw(rig, rig.gcs_mav.mission_set_current_encode(SYSID, COMPID, 9))
    assert current_of(rig.a.frames) == [] and texts(rig.a.take()) == ["Mission: item 9 not in 1..6"]


def test_do_set_mission_current_command():
    rig = with_six()
    assert rig.command(MAV.MAV_CMD_DO_SET_MISSION_CURRENT, 3) == (R.MAV_RESULT_ACCEPTED, "")
    assert rig.core.mission_status.seq == 3
    assert rig.command(MAV.MAV_CMD_DO_SET_MISSION_CURRENT, -1) == (R.MAV_RESULT_ACCEPTED, "")
    assert rig.core.mission_status.seq == 3
    assert rig.command(MAV.MAV_CMD_DO_SET_MISSION_CURRENT, 8) == (R.MAV_RESULT_DENIED, "Mission: item 8 not in 1..6")
    assert rig.command(MAV.MAV_CMD_DO_SET_MISSION_CURRENT, 2, 1)[0] == R.MAV_RESULT_DENIED


def test_extended_frames_are_signed_when_the_vehicle_signs_and_the_signature_checks():
    key = bytes(range(32))
    rig = Rig()
    s = rig.mav.signing
    s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = key, True, 0, 1000
    [frame] = raw(rig, rig.gcs_mav.mission_request_list_encode(SYSID, COMPID, 0))
    assert frame[2] & 0x01  # IFLAG_SIGNED
    gcs = codec(0)
    gcs.signing.secret_key = key  # verify incoming signatures
    [count] = gcs.parse_buffer(frame)
    assert count.get_type() == "MISSION_COUNT" and count.get_signed()
    assert rig.mav.signing.timestamp == 1001
