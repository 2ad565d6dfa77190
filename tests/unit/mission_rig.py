"""The mission tests' helpers over :mod:`tests.unit.shell_rig`'s ``Rig``: the six-item plan, items as field
tuples, whole uploads and downloads answered message by message, raw frames, and a rig flying the plan in AUTO."""

from autopilot.core.flight import Mode
from autopilot.core.mission import Cmd, Frame, MissionState
from autopilot.wire.dialect import MAV, codec

from .shell_rig import COMPID, GCS_COMP, GCS_SYS, SYSID, Rig, of_type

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


def auto_with_six():
    """Flying the six-item plan in AUTO."""
    rig = Rig()
    rig.flying(3.0)
    with_six(rig)
    assert rig.core.set_mode(Mode.AUTO).ok
    rig.run_for(0.5)
    assert rig.core.mission_status.state == MissionState.ACTIVE
    return rig
