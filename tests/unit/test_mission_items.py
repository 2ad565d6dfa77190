"""The core's mission checks: each MAV_MISSION_RESULT an item can earn, the capacity, sequence numbers, and the
stored record's round trip."""

import math

import pytest

from autopilot.core.mission import (
    MISSION_CAPACITY,
    Cmd,
    Frame,
    Mission,
    MissionItem,
    Result,
    check_count,
    check_item,
)

pytestmark = pytest.mark.unit

REL = Frame.GLOBAL_RELATIVE_ALT_INT


def it(seq=1, cmd=Cmd.NAV_WAYPOINT, frame=REL, z=10.0, p1=0.0, p2=0.0):
    return MissionItem(seq, frame, cmd, param1=p1, param2=p2, z=z)


@pytest.mark.parametrize(
    "item, result",
    [
        (it(cmd=Cmd.NAV_WAYPOINT), Result.ACCEPTED),
        (it(cmd=Cmd.NAV_WAYPOINT, z=0.0), Result.ACCEPTED),  # 0: hold the altitude it is at
        (it(cmd=Cmd.NAV_TAKEOFF, z=0.0), Result.INVALID_PARAM7),
        (it(cmd=183), Result.UNSUPPORTED),  # DO_SET_SERVO
        (it(cmd=Cmd.NAV_WAYPOINT, frame=Frame.MISSION), Result.UNSUPPORTED_FRAME),
        (it(cmd=Cmd.NAV_RETURN_TO_LAUNCH, frame=Frame.MISSION), Result.ACCEPTED),  # as MAVSDK sends it
        (it(cmd=Cmd.NAV_WAYPOINT, frame=1), Result.UNSUPPORTED_FRAME),  # LOCAL_NED
        (it(seq=3, cmd=Cmd.DO_JUMP, frame=Frame.MISSION, p1=1, p2=2), Result.ACCEPTED),
        (it(cmd=Cmd.NAV_WAYPOINT, z=500.0), Result.INVALID_PARAM7),
        (it(cmd=Cmd.NAV_WAYPOINT, z=math.nan), Result.INVALID_PARAM7),
        (it(cmd=Cmd.NAV_WAYPOINT, frame=Frame.GLOBAL_INT, z=700.0), Result.ACCEPTED),  # AMSL: checked in flight
        (it(cmd=Cmd.NAV_WAYPOINT, p1=-1.0), Result.INVALID_PARAM1),
        (it(cmd=Cmd.NAV_LOITER_TIME, p1=math.inf), Result.INVALID_PARAM1),
        (it(cmd=Cmd.CONDITION_DELAY, frame=Frame.MISSION, p1=-2.0), Result.INVALID_PARAM1),
        (it(cmd=Cmd.NAV_DELAY, frame=Frame.MISSION, p1=5.0), Result.ACCEPTED),  # MAVSDK's loiter_time_s
        (it(cmd=Cmd.NAV_DELAY, frame=Frame.MISSION, p1=-1.0), Result.INVALID_PARAM1),  # a time of day
        (it(cmd=Cmd.NAV_CONTINUE_AND_CHANGE_ALT, p1=3.0), Result.INVALID_PARAM1),
        (it(seq=3, cmd=Cmd.DO_JUMP, p1=3, p2=1), Result.INVALID_PARAM1),  # onto itself
        (it(seq=3, cmd=Cmd.DO_JUMP, p1=9, p2=1), Result.INVALID_PARAM1),  # past the end
        (it(seq=3, cmd=Cmd.DO_JUMP, p1=1.5, p2=1), Result.INVALID_PARAM1),
        (it(seq=3, cmd=Cmd.DO_JUMP, p1=1, p2=-3), Result.INVALID_PARAM2),
        (it(seq=3, cmd=Cmd.DO_JUMP, p1=1, p2=-1), Result.ACCEPTED),  # forever
        (it(cmd=Cmd.DO_CHANGE_SPEED, p1=5.0, p2=1.0), Result.INVALID_PARAM1),
        (it(cmd=Cmd.DO_CHANGE_SPEED, p1=2.0, p2=0.0), Result.INVALID_PARAM2),
        (it(cmd=Cmd.DO_CHANGE_SPEED, p1=2.0, p2=-2.0), Result.ACCEPTED),
        (it(seq=0, cmd=999, frame=77), Result.ACCEPTED),  # home: replaced by the vehicle's own
    ],
)
def test_check_item_gives_the_specific_result(item, result):
    check = check_item(item, 5, 120.0)
    assert check.result == result
    assert check.ok == (result == Result.ACCEPTED)
    if not check.ok:
        assert check.reason.startswith(f"item {item.seq}:")


def test_capacity_and_sequence():
    assert check_count(MISSION_CAPACITY).ok
    assert check_count(MISSION_CAPACITY + 1).result == Result.NO_SPACE
    items = [it(seq=0), it(seq=2)]
    m, check = Mission.checked(items, 120.0)
    assert m is None and check.result == Result.INVALID_SEQUENCE


def test_the_stored_record_round_trips_and_its_id_follows_the_content():
    items = [it(seq=0), it(seq=1, cmd=Cmd.NAV_TAKEOFF), it(seq=2, z=15.0, p1=3.0), it(seq=3, cmd=Cmd.NAV_LAND, z=0.0)]
    m, _ = Mission.checked(items, 120.0)
    assert m is not None and m.count == 4 and m.total == 3
    back, check = Mission.from_json(m.to_json(), 120.0)
    assert check.ok and back == m and back.opaque_id == m.opaque_id != 0
    changed, _ = Mission.checked(items[:2] + [it(seq=2, z=16.0, p1=3.0)] + items[3:], 120.0)
    assert changed is not None and changed.opaque_id != m.opaque_id
    other_home, _ = Mission.checked([it(seq=0, z=400.0)] + items[1:], 120.0)
    assert other_home is not None and other_home.opaque_id == m.opaque_id  # home is not the plan
    bad, check = Mission.from_json([{"seq": 0}], 120.0)
    assert bad is None and check.result == Result.ERROR
