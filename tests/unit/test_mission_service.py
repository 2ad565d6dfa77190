"""The mission protocol without sockets (mavlink.io/en/services/mission.html): every message packed by a ground
station's codec, every answer parsed back from the link it went out on. Upload and download, the legacy float
messages, re-requests (out of order, and on the rig's wall clock), one uploader at a time, every error result with
the previous mission kept, clear, set current, MISSION_CURRENT / MISSION_ITEM_REACHED, the opaque ids appended to
the dialect's messages, and the mission file."""

import json
import struct

import numpy as np
import pytest

from autopilot.core.flight import Mode
from autopilot.core.mission import MISSION_CAPACITY, Cmd, Frame, MissionState
from autopilot.shell.mission_service import REQUEST_RESEND_S, UPLOAD_TIMEOUT_S
from autopilot.shell.mission_store import MissionStore
from autopilot.wire.dialect import MAV, codec
from autopilot.wire.instance import HOME_LAT_E7, HOME_LON_E7

from .shell_rig import COMPID, GCS_COMP, GCS_SYS, SYSID, Rig, of_type, texts

pytestmark = pytest.mark.unit

REL = Frame.GLOBAL_RELATIVE_ALT_INT
R = MAV  # MAV_MISSION_RESULT names
# The plan after home: takeoff 10 m, waypoint 15 m hold 3 s, loiter 5 s at 15 m, change to 8 m,
# waypoint hold 2 s, land. (command, z, param1) each.
SIX = (
    (Cmd.NAV_TAKEOFF, 10.0, 0.0),
    (Cmd.NAV_WAYPOINT, 15.0, 3.0),
    (Cmd.NAV_LOITER_TIME, 15.0, 5.0),
    (Cmd.NAV_CONTINUE_AND_CHANGE_ALT, 8.0, 0.0),
    (Cmd.NAV_WAYPOINT, 8.0, 2.0),
    (Cmd.NAV_LAND, 0.0, 0.0),
)
OTHER = codec(254, 191)  # a second ground station


def items_of(specs, frame=REL):
    """MISSION_ITEM_INT field tuples (seq, frame, command, p1, p2, x, y, z) of home + ``specs``."""
    out = [(0, Frame.GLOBAL_INT, Cmd.NAV_WAYPOINT, 0.0, 0.0, 473977420, 85455940, 488.0)]
    for i, spec in enumerate(specs):
        cmd, z, p1 = spec[:3]
        p2 = spec[3] if len(spec) > 3 else 0.0
        out.append((i + 1, frame, cmd, p1, p2, 473977420 + i, 85455940, z))
    return out


def xy(items):
    return [(it[5], it[6]) for it in items]


def item_msg(mav, it, legacy=False):
    seq, frame, cmd, p1, p2, x, y, z = it
    if legacy:
        return mav.mission_item_encode(SYSID, COMPID, seq, frame, cmd, 0, 1, p1, p2, 0, 0, x / 1e7, y / 1e7, z, 0)
    return mav.mission_item_int_encode(SYSID, COMPID, seq, frame, cmd, 0, 1, p1, p2, 0, 0, x, y, z, 0)


def raw(rig, msg, link=None, mav=None):
    """Hand ``msg`` to the inbound router as received on ``link``; the frames ``link`` got, unparsed."""
    link = link or rig.a
    link.take()
    parsed = codec(0).parse_buffer(msg.pack(mav or rig.gcs_mav))
    rig.inbound.receive(parsed[0], link)
    frames = list(link.frames)
    return frames


def payload(buf, size):
    """A frame's payload zero-filled to ``size`` (MAVLink 2 trims trailing zeros)."""
    body = buf[10 : 10 + buf[1]]
    return body + bytes(size - len(body))


def acks(msgs):
    return [m.type for m in of_type(msgs, "MISSION_ACK")]


def upload(rig, items, mav=None, link=None, legacy=False):
    """A whole upload answered request by request; returns everything the link got after the COUNT."""
    mav = mav or rig.gcs_mav
    got = rig.send(mav.mission_count_encode(SYSID, COMPID, len(items), 0), link=link, mav=mav)
    seen = list(got)
    for _ in range(len(items) + 2):
        reqs = of_type(got, "MISSION_REQUEST_INT") + of_type(got, "MISSION_REQUEST")
        if not reqs:
            break
        got = rig.send(item_msg(mav, items[reqs[-1].seq], legacy), link=link, mav=mav)
        seen += got
    return seen


def download(rig, legacy=False):
    """(count, items 1..n as field tuples, home item) downloaded with MISSION_REQUEST_INT (or MISSION_REQUEST)."""
    [count] = of_type(rig.send(rig.gcs_mav.mission_request_list_encode(SYSID, COMPID, 0)), "MISSION_COUNT")
    got = []
    for seq in range(count.count):
        req = rig.gcs_mav.mission_request_encode if legacy else rig.gcs_mav.mission_request_int_encode
        [it] = rig.send(req(SYSID, COMPID, seq, 0))
        assert it.get_type() == ("MISSION_ITEM" if legacy else "MISSION_ITEM_INT") and it.seq == seq
        assert (it.target_system, it.target_component) == (GCS_SYS, GCS_COMP)
        x, y = (round(it.x * 1e7), round(it.y * 1e7)) if legacy else (it.x, it.y)
        got.append((it.seq, it.frame, it.command, it.param1, it.param2, x, y, it.z))
    assert rig.send(rig.gcs_mav.mission_ack_encode(SYSID, COMPID, R.MAV_MISSION_ACCEPTED, 0)) == []
    return count.count, got[1:], got[0] if got else None


def with_six(rig=None):
    rig = rig or Rig()
    assert acks(upload(rig, items_of(SIX))) == [R.MAV_MISSION_ACCEPTED]
    return rig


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


def auto_with_six():
    """Flying the six-item plan in AUTO."""
    rig = Rig()
    rig.flying(3.0)
    with_six(rig)
    assert rig.core.set_mode(Mode.AUTO).ok
    rig.run_for(0.5)
    assert rig.core.mission_status.state == MissionState.ACTIVE
    return rig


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


def test_reached_items_are_sent_before_the_next_current_item_in_the_tick_they_happen():
    rig = auto_with_six()
    events = []
    end = rig.core.time_s + 40.0
    while rig.core.time_s < end and rig.core.armed:
        rig.loop.tick()
        rig.missions.notify()
        for m in rig.a.take():
            if m.get_type() == "MISSION_ITEM_REACHED":
                events.append(("reached", m.seq))
            elif m.get_type() == "MISSION_CURRENT":
                events.append(("current", m.seq))
    reached = [seq for kind, seq in events if kind == "reached"]
    assert reached == [1, 2, 3, 4, 5, 6]
    for seq in range(2, 7):  # each item reached before the next one is current
        assert events.index(("reached", seq - 1)) < events.index(("current", seq))
    assert rig.core.mission_status.state == MissionState.COMPLETE and not rig.core.armed


# -- commands ------------------------------------------------------------------------------------------------------
def test_mission_start_from_the_ground_needs_a_takeoff_item():
    rig = Rig().armed()
    assert acks(upload(rig, items_of(SIX[1:]))) == [R.MAV_MISSION_ACCEPTED]
    assert rig.command(MAV.MAV_CMD_MISSION_START, 0, 0) == (R.MAV_RESULT_DENIED, "Auto: Missing Takeoff Cmd")
    assert acks(upload(rig, items_of(SIX))) == [R.MAV_MISSION_ACCEPTED]
    assert rig.command(MAV.MAV_CMD_MISSION_START, 0, 0) == (R.MAV_RESULT_ACCEPTED, "")
    assert rig.core.mode == Mode.AUTO


def test_do_set_mission_current_command():
    rig = with_six()
    assert rig.command(MAV.MAV_CMD_DO_SET_MISSION_CURRENT, 3) == (R.MAV_RESULT_ACCEPTED, "")
    assert rig.core.mission_status.seq == 3
    assert rig.command(MAV.MAV_CMD_DO_SET_MISSION_CURRENT, -1) == (R.MAV_RESULT_ACCEPTED, "")
    assert rig.core.mission_status.seq == 3
    assert rig.command(MAV.MAV_CMD_DO_SET_MISSION_CURRENT, 8) == (R.MAV_RESULT_DENIED, "Mission: item 8 not in 1..6")
    assert rig.command(MAV.MAV_CMD_DO_SET_MISSION_CURRENT, 2, 1)[0] == R.MAV_RESULT_DENIED


# -- the mission file --------------------------------------------------------------------------------------------
def test_store_round_trip_and_load_at_start(tmp_path):
    rig = with_six()
    store = MissionStore(tmp_path / "missions.json")
    store.save(rig.core.mission)
    doc = json.loads((tmp_path / "missions.json").read_text())
    assert doc["format"] == "vtol-sitl-mission" and len(doc["items"]) == 7
    fresh = Rig()
    fresh.missions.store = store
    assert fresh.missions.load() is None
    assert fresh.core.mission == rig.core.mission and fresh.core.mission_status.total == 6


@pytest.mark.parametrize(
    "content", [b"{nope", b'{"format": "vtol-sitl-mission", "items": 3}', b'{"format": "x"}', b"[]"]
)
def test_bad_mission_file_is_set_aside_with_a_warning(tmp_path, content):
    path = tmp_path / "missions.json"
    path.write_bytes(content)
    mission, warning = MissionStore(path).load(120.0)
    assert mission.count == 0 and "missions.json.corrupt-1" in warning and "no mission" in warning
    assert (tmp_path / "missions.json.corrupt-1").read_bytes() == content and not path.exists()


def test_stored_mission_with_a_bad_item_is_set_aside(tmp_path):
    rig = with_six()
    path = tmp_path / "missions.json"
    MissionStore(path).save(rig.core.mission)
    doc = json.loads(path.read_text())
    doc["items"][2]["z"] = 5000.0  # above ALT_MAX
    path.write_text(json.dumps(doc))
    mission, warning = MissionStore(path).load(120.0)
    assert mission.count == 0 and "item 2" in warning


def test_upload_and_clear_write_the_file_before_the_ack(tmp_path):
    rig = Rig()
    path = tmp_path / "missions.json"
    rig.missions.store = MissionStore(path)
    with_six(rig)
    assert len(json.loads(path.read_text())["items"]) == 7
    rig.send(rig.gcs_mav.mission_clear_all_encode(SYSID, COMPID, 0))
    assert json.loads(path.read_text())["items"] == []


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
