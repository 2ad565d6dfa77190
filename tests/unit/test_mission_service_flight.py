"""The mission flown and kept: MISSION_ITEM_REACHED before the next MISSION_CURRENT, MAV_CMD_MISSION_START, and the
mission file (round trip, load at start, bad files set aside, written before the ACK). The helpers: ``mission_rig``."""

import json

import pytest

from autopilot.core.flight import Mode
from autopilot.core.mission import MissionState
from autopilot.shell.mission_store import MissionStore
from autopilot.wire.dialect import MAV

from .mission_rig import SIX, R, acks, auto_with_six, items_of, upload, with_six
from .shell_rig import COMPID, SYSID, Rig

pytestmark = pytest.mark.unit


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
