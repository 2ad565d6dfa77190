"""The mission protocol without sockets (mavlink.io/en/services/mission.html): uploads. Every message packed by a
ground station's codec, every answer parsed back from the link it went out on (the helpers: ``mission_rig``).
Upload and download, the legacy float messages, re-requests (out of order, and on the rig's wall clock), one
uploader at a time, every error result with the previous mission kept, and the opaque ids appended to the dialect's
messages. Clear and the current item: ``test_mission_service_current.py``; flying it and the mission file:
``test_mission_service_flight.py``."""

import struct

import numpy as np
import pytest

from autopilot.core.mission import MISSION_CAPACITY, Cmd, Frame
from autopilot.shell.mission_service import REQUEST_RESEND_S, UPLOAD_TIMEOUT_S
from autopilot.wire.dialect import MAV, codec
from autopilot.wire.instance import HOME_LAT_E7, HOME_LON_E7

from .mission_rig import OTHER, REL, SIX, R, acks, download, item_msg, items_of, payload, raw, upload, with_six, xy
from .shell_rig import COMPID, GCS_COMP, GCS_SYS, SYSID, Rig, of_type, texts

pytestmark = pytest.mark.unit


# -- upload and download -----------------------------------------------------------------------------------------
def test_upload_asks_each_item_and_download_gives_them_back():
    rig = Rig().ready()  # home's altitude known
    items = items_of(SIX)
    got = upload(rig, items)
    assert [m.seq for m in of_type(got, "MISSION_REQUEST_INT")] == list(range(7))
    assert all((m.target_system, m.target_component, m.mission_type) == (GCS_SYS, GCS_COMP, 0) for m in got[:-1])
    [ack] = of_type(got, "MISSION_ACK")
    assert (ack.type, ack.target_system, ack.target_component) == (R.MAV_MISSION_ACCEPTED, GCS_SYS, GCS_COMP)
    assert rig.core.mission.count == 7 and rig.core.mission.total == 6
    count, flown, home = download(rig)
    assert count == 7 and flown == items[1:]
    # Item 0 is the vehicle's home (ArduPilot), whatever was uploaded there.
    assert home == (0, MAV.MAV_FRAME_GLOBAL, Cmd.NAV_WAYPOINT, 0.0, 0.0, HOME_LAT_E7, HOME_LON_E7, home[7])
    assert home[7] == pytest.approx(rig.core.home_amsl_m, abs=1e-3)


def test_opaque_id_appended_to_count_and_ack_and_pymavlink_still_decodes_them():
    rig = Rig()
    count_msg = rig.gcs_mav.mission_count_encode(SYSID, COMPID, 1, 0)
    raw(rig, count_msg)
    frames = raw(rig, item_msg(rig.gcs_mav, items_of(())[0]))
    [ack_frame, text_frame] = frames  # the ACK, then the report to every station
    assert texts(codec(0).parse_buffer(text_frame)) == ["Mission: 0 items received"]  # home only
    opaque = rig.core.mission.opaque_id
    assert opaque != 0
    assert struct.unpack_from("<I", payload(ack_frame, 8), 4)[0] == opaque  # MISSION_ACK.opaque_id
    [count_frame] = raw(rig, rig.gcs_mav.mission_request_list_encode(SYSID, COMPID, 0))
    assert count_frame[1] > 4  # longer than the dialect's MISSION_COUNT: the extension is there
    assert struct.unpack_from("<I", payload(count_frame, 9), 5)[0] == opaque  # MISSION_COUNT.opaque_id
    [count] = codec(0).parse_buffer(count_frame)
    assert (count.get_type(), count.count, count.mission_type) == ("MISSION_COUNT", 1, 0)


def test_legacy_uploader_is_asked_with_mission_request_and_floats_become_deg_e7():
    rig = Rig()
    items = items_of(SIX)
    got = upload(rig, items, legacy=True)
    # The first request cannot know; once the sender uses MISSION_ITEM it is asked with MISSION_REQUEST.
    assert [m.get_type() for m in got if m.get_type().startswith("MISSION_REQ")] == ["MISSION_REQUEST_INT"] + [
        "MISSION_REQUEST"
    ] * 6
    assert acks(got) == [R.MAV_MISSION_ACCEPTED]
    # MISSION_ITEM carries float32 degrees: the stored degE7 is what that float says.
    stored = rig.core.mission.items
    as_sent = [(round(float(np.float32(x / 1e7)) * 1e7), round(float(np.float32(y / 1e7)) * 1e7)) for x, y in xy(items)]
    assert [(it.x, it.y) for it in stored[1:]] == as_sent[1:]
    count, flown, _ = download(rig, legacy=True)
    assert count == 7 and [f[:5] + (f[7],) for f in flown] == [it[:5] + (it[7],) for it in items[1:]]
    assert all(abs(a - b) <= 50 for f, e in zip(xy(flown), as_sent[1:]) for a, b in zip(f, e))  # float32 steps
    # A sender known to be legacy is asked with MISSION_REQUEST from the first item on, until it uses the INT form.
    got = rig.send(rig.gcs_mav.mission_count_encode(SYSID, COMPID, 2, 0))
    assert [m.get_type() for m in got] == ["MISSION_REQUEST"]
    got = rig.send(item_msg(rig.gcs_mav, items[0]))
    assert [m.get_type() for m in got] == ["MISSION_REQUEST_INT"]


def test_count_zero_clears_the_mission():
    rig = with_six()
    got = rig.send(rig.gcs_mav.mission_count_encode(SYSID, COMPID, 0, 0))
    assert acks(got) == [R.MAV_MISSION_ACCEPTED] and rig.core.mission.count == 0
    assert download(rig) == (0, [], None)


def test_same_station_sending_count_again_restarts_its_upload():
    rig = with_six()
    items = items_of(SIX[:2])
    rig.send(rig.gcs_mav.mission_count_encode(SYSID, COMPID, 3, 0))
    rig.send(item_msg(rig.gcs_mav, items[0]))
    got = upload(rig, items)  # COUNT again: asked from item 0
    assert of_type(got, "MISSION_REQUEST_INT")[0].seq == 0 and acks(got) == [R.MAV_MISSION_ACCEPTED]
    assert rig.core.mission.count == 3


def test_lost_final_ack_is_sent_again_when_the_last_item_comes_again():
    rig = with_six()
    items = items_of(SIX)
    assert acks(rig.send(item_msg(rig.gcs_mav, items[-1]))) == [R.MAV_MISSION_ACCEPTED]
    assert rig.send(item_msg(rig.gcs_mav, items[3])) == []  # a stray item outside an upload: ignored


# -- re-requests -------------------------------------------------------------------------------------------------
def test_out_of_order_and_duplicate_items_get_the_expected_item_requested_again():
    rig = Rig()
    items = items_of(SIX)
    rig.send(rig.gcs_mav.mission_count_encode(SYSID, COMPID, 7, 0))
    [req] = rig.send(item_msg(rig.gcs_mav, items[2]))  # item 2 before 0
    assert (req.get_type(), req.seq) == ("MISSION_REQUEST_INT", 0)
    rig.send(item_msg(rig.gcs_mav, items[0]))
    [req] = rig.send(item_msg(rig.gcs_mav, items[0]))  # a duplicate
    assert (req.get_type(), req.seq) == ("MISSION_REQUEST_INT", 1)
    assert rig.missions.uploading and rig.core.mission.count == 0


def test_silence_gets_a_re_request_each_second_then_the_upload_is_cancelled_and_the_old_mission_kept():
    rig = with_six()
    old = rig.core.mission
    items = items_of(SIX[:1])
    rig.send(rig.gcs_mav.mission_count_encode(SYSID, COMPID, 2, 0))
    rig.send(item_msg(rig.gcs_mav, items[0]))
    rig.a.take()
    requests, t0 = [], rig.wall_s
    while rig.wall_s - t0 < UPLOAD_TIMEOUT_S + 1.0:
        rig.wall_s += 0.05  # the wall task's period
        rig.missions.poll()
        for m in rig.a.take():
            requests.append((m.get_type(), getattr(m, "seq", None), getattr(m, "type", None), rig.wall_s - t0))
    resends = [r for r in requests if r[0] == "MISSION_REQUEST_INT"]
    assert {r[1] for r in resends} == {1}
    gaps = [b[3] - a[3] for a, b in zip(resends, resends[1:])]
    assert resends[0][3] == pytest.approx(REQUEST_RESEND_S, abs=0.06) and all(
        g == pytest.approx(1.0, abs=0.06) for g in gaps
    )
    assert [r[:3] for r in requests[-2:]] == [
        ("MISSION_ACK", None, R.MAV_MISSION_OPERATION_CANCELLED),
        ("STATUSTEXT", None, None),  # "Mission upload cancelled at item 1", to every station
    ]
    assert requests[-1][3] == pytest.approx(UPLOAD_TIMEOUT_S, abs=0.06)
    assert rig.core.mission is old and not rig.missions.uploading
    assert rig.b.take() == [] or not of_type(rig.b.take(), "MISSION_REQUEST_INT")


def test_the_uploader_cancelling_with_an_ack_keeps_the_old_mission():
    rig = with_six()
    old = rig.core.mission
    rig.send(rig.gcs_mav.mission_count_encode(SYSID, COMPID, 3, 0))
    # A late ACCEPTED (the end of a download the station made before) does not end the upload.
    assert rig.send(rig.gcs_mav.mission_ack_encode(SYSID, COMPID, R.MAV_MISSION_ACCEPTED, 0)) == []
    assert rig.missions.uploading
    rig.send(rig.gcs_mav.mission_ack_encode(SYSID, COMPID, R.MAV_MISSION_OPERATION_CANCELLED, 0))
    assert not rig.missions.uploading and rig.core.mission is old


# -- one uploader at a time --------------------------------------------------------------------------------------
def test_second_station_is_denied_while_an_upload_runs_and_its_items_never_mixed_in():
    rig = with_six()
    old = rig.core.mission
    items = items_of(SIX[:2])
    rig.send(rig.gcs_mav.mission_count_encode(SYSID, COMPID, 3, 0))
    got = rig.send(OTHER.mission_count_encode(SYSID, COMPID, 2, 0), link=rig.b, mav=OTHER)
    assert [(m.type, m.target_system) for m in of_type(got, "MISSION_ACK")] == [(R.MAV_MISSION_DENIED, 254)]
    assert texts(got) == ["Mission: another upload in progress"]
    other_items = items_of(((Cmd.NAV_TAKEOFF, 30.0, 0.0),))
    assert acks(rig.send(item_msg(OTHER, other_items[0]), link=rig.b, mav=OTHER)) == [R.MAV_MISSION_DENIED]
    assert acks(rig.send(item_msg(OTHER, other_items[1]), link=rig.b, mav=OTHER)) == [R.MAV_MISSION_DENIED]
    # Downloads wait too (ArduPilot), and the first station's upload carries on untouched.
    assert acks(rig.send(OTHER.mission_request_list_encode(SYSID, COMPID, 0), link=rig.b, mav=OTHER)) == [
        R.MAV_MISSION_DENIED
    ]
    assert rig.core.mission is old
    got = []
    for it in items:
        got += rig.send(item_msg(rig.gcs_mav, it))
    assert acks(got) == [R.MAV_MISSION_ACCEPTED]
    assert [(it.command, it.z) for it in rig.core.mission.items[1:]] == [
        (Cmd.NAV_TAKEOFF, 10.0),
        (Cmd.NAV_WAYPOINT, 15.0),
    ]
    # Once it is done, the second station may upload.
    assert acks(upload(rig, other_items, mav=OTHER, link=rig.b)) == [R.MAV_MISSION_ACCEPTED]


# -- each error result, the previous mission kept ----------------------------------------------------------------
BAD_ITEMS = [
    (R.MAV_MISSION_UNSUPPORTED, (MAV.MAV_CMD_DO_SET_SERVO, 0.0, 1.0), REL),
    (R.MAV_MISSION_UNSUPPORTED_FRAME, (Cmd.NAV_WAYPOINT, 5.0, 0.0), MAV.MAV_FRAME_LOCAL_NED),
    (R.MAV_MISSION_INVALID_PARAM1, (Cmd.NAV_WAYPOINT, 5.0, -1.0), REL),
    (R.MAV_MISSION_INVALID_PARAM2, (Cmd.DO_JUMP, 0.0, 1.0, -5.0), Frame.MISSION),
    (R.MAV_MISSION_INVALID_PARAM7, (Cmd.NAV_TAKEOFF, 500.0, 0.0), REL),  # above ALT_MAX
]


@pytest.mark.parametrize("result, spec, frame", BAD_ITEMS)
def test_a_bad_item_ends_the_upload_with_its_result_and_keeps_the_old_mission(result, spec, frame):
    rig = with_six()
    old = rig.core.mission
    items = items_of((SIX[0], spec, SIX[-1]))
    items[2] = items[2][:1] + (frame,) + items[2][2:]
    got = upload(rig, items)
    assert [m.seq for m in of_type(got, "MISSION_REQUEST_INT")] == [0, 1, 2]  # nothing asked after the bad one
    assert acks(got) == [result]
    assert rig.core.mission is old and not rig.missions.uploading
    assert texts(got)[-1].startswith("Mission rejected: item 2")


def test_legacy_item_whose_latitude_does_not_fit_is_invalid_param5():
    rig = with_six()
    old = rig.core.mission
    items = items_of(SIX[:1])
    items[1] = items[1][:5] + (int(1e17),) + items[1][6:]  # 1e10 degrees
    assert acks(upload(rig, items, legacy=True)) == [R.MAV_MISSION_INVALID_PARAM5_X]
    assert rig.core.mission is old


def test_count_beyond_the_capacity_is_no_space():
    rig = with_six()
    old = rig.core.mission
    got = rig.send(rig.gcs_mav.mission_count_encode(SYSID, COMPID, MISSION_CAPACITY + 1, 0))
    assert acks(got) == [R.MAV_MISSION_NO_SPACE] and not of_type(got, "MISSION_REQUEST_INT")
    assert rig.core.mission is old and f"holds {MISSION_CAPACITY}" in texts(got)[-1]
    assert not of_type(rig.send(rig.gcs_mav.mission_count_encode(SYSID, COMPID, MISSION_CAPACITY, 0)), "MISSION_ACK")


@pytest.mark.parametrize("seq", [7, 100])
def test_download_of_an_item_beyond_the_list_is_invalid_sequence(seq):
    rig = with_six()
    assert acks(rig.send(rig.gcs_mav.mission_request_int_encode(SYSID, COMPID, seq, 0))) == [
        R.MAV_MISSION_INVALID_SEQUENCE
    ]
    assert rig.core.mission.count == 7


@pytest.mark.parametrize("mission_type", [3, 255])
def test_unknown_mission_types_unsupported(mission_type):
    rig = with_six()
    old = rig.core.mission
    m = rig.gcs_mav
    for msg in (
        m.mission_count_encode(SYSID, COMPID, 2, mission_type),
        m.mission_request_list_encode(SYSID, COMPID, mission_type),
        m.mission_request_int_encode(SYSID, COMPID, 0, mission_type),
        m.mission_clear_all_encode(SYSID, COMPID, mission_type),
    ):
        got = rig.send(msg)
        assert [(a.type, a.mission_type) for a in of_type(got, "MISSION_ACK")] == [
            (R.MAV_MISSION_UNSUPPORTED, mission_type)
        ]
    assert rig.core.mission is old
