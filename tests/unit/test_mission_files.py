"""Mission files: QGroundControl's .plan and QGC WPL 110 read and written, round trips, DO_JUMP ids, one-line errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_scripts.mission_files import (
    MissionFileError,
    read_mission,
    read_plan,
    read_waypoints,
    write_mission,
    write_plan,
    write_waypoints,
)

pytestmark = pytest.mark.unit

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "missions"
NAMES = ("six_items", "survey_three_levels", "loiter_to_alt", "do_jump_loop")


def same(a, b) -> bool:
    return len(a) == len(b) and all(x.same_as(y, tol=1e-9) for x, y in zip(a, b))


@pytest.mark.parametrize("name", NAMES)
def test_each_example_is_the_same_mission_in_both_formats(name):
    plan = read_plan(EXAMPLES / f"{name}.plan")
    wpl = read_waypoints(EXAMPLES / f"{name}.waypoints")
    assert same(plan.items, wpl.items) and not plan.warnings
    assert plan.items[0].seq == 0 and plan.items[0].frame == mavlink.MAV_FRAME_GLOBAL
    assert [it.seq for it in plan.items] == list(range(len(plan.items)))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("suffix", (".plan", ".waypoints"))
def test_round_trip(tmp_path, name, suffix):
    items = read_mission(EXAMPLES / f"{name}{suffix}").items
    out = tmp_path / f"again{suffix}"
    write_mission(out, items)
    assert same(read_mission(out).items, items)
    # and across formats
    other = tmp_path / ("x.waypoints" if suffix == ".plan" else "x.plan")
    write_mission(other, items)
    assert same(read_mission(other).items, items)


def test_six_item_example_is_the_plan_the_closed_loop_flies():
    from tests.closed_loop.test_missions import SIX  # the plan: (command, altitude, param1)

    items = read_plan(EXAMPLES / "six_items.plan").items[1:]
    spec = [(int(c), *([*rest, 0.0, 0.0][:2])) for c, *rest in SIX]  # z and param1 default to 0
    assert [(it.command, it.z, it.param1) for it in items] == spec
    assert all(it.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT for it in items)


def plan_doc(items, home=(47.0, 8.0, 400.0), **extra) -> dict:
    return {"fileType": "Plan", "version": 1, "mission": {"items": items, "plannedHomePosition": list(home)}, **extra}


def simple(command, z, p1=0.0, p2=0.0, jump_id=None, frame=3, params=None):
    obj = {
        "type": "SimpleItem",
        "command": command,
        "frame": frame,
        "autoContinue": True,
        "params": params if params is not None else [p1, p2, 0, None, 47.0, 8.0, z],
    }
    if jump_id is not None:
        obj["doJumpId"] = jump_id
    return obj


def write_json(tmp_path, doc, name="m.plan") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_do_jump_id_becomes_the_target_sequence_number(tmp_path):
    # doJumpIds that are not the sequence numbers (as after QGroundControl deletes items): 10, 20, 30
    doc = plan_doc(
        [
            simple(22, 5, jump_id=10),
            simple(16, 8, p1=1, jump_id=20),
            simple(177, 0, p1=20, p2=3, jump_id=30, frame=2, params=[20, 3, 0, 0, 0, 0, 0]),
        ]
    )
    items = read_plan(write_json(tmp_path, doc)).items
    assert items[3].command == mavlink.MAV_CMD_DO_JUMP and items[3].param1 == 2 and items[3].param2 == 3
    assert math.isnan(items[1].param4)  # null in the plan is NaN
    assert items[0].z == 400.0 and items[0].x == 470000000  # home AMSL, degE7
    out = tmp_path / "out.plan"
    write_plan(out, items)
    assert same(read_plan(out).items, items)  # written back with doJumpId = seq


def test_fence_and_rally_are_ignored_with_a_warning(tmp_path):
    doc = plan_doc(
        [simple(22, 5, jump_id=1)],
        geoFence={"polygons": [{"polygon": [[47, 8], [47.1, 8], [47, 8.1]]}], "circles": [], "version": 2},
        rallyPoints={"points": [[47, 8, 20]], "version": 2},
    )
    m = read_plan(write_json(tmp_path, doc))
    assert len(m.items) == 2 and len(m.warnings) == 2
    assert "geoFence ignored" in m.warnings[0] and "rallyPoints ignored" in m.warnings[1]


@pytest.mark.parametrize(
    "doc,where,what",
    [
        (plan_doc([{"type": "ComplexItem", "complexItemType": "survey"}]), "item 1", "ComplexItem (survey)"),
        (plan_doc([simple(22, 5), {"type": "Waypoint"}]), "item 2", "unknown item type 'Waypoint'"),
        (plan_doc([simple(22, 5, params=[0, 0, 0])]), "item 1", '"params" must be a list of 7'),
        (plan_doc([simple(22, 5, params=[0, "x", 0, 0, 0, 0, 5])]), "item 1", "param2 'x' is not a number"),
        (plan_doc([simple(177, 0, p1=9, frame=2)]), "item 1", "DO_JUMP to doJumpId 9: no item has it"),
        (plan_doc([simple(22, 5), simple(16, None, frame=0)]), "item 2", "no altitude (param7 null)"),
        ({"fileType": "Plan", "mission": {"items": []}}, "", "plannedHomePosition"),
        ({"fileType": "KML"}, "", 'no "fileType": "Plan"'),
    ],
)
def test_bad_plans_fail_in_one_line_naming_file_item_and_fault(tmp_path, doc, where, what):
    path = write_json(tmp_path, doc)
    with pytest.raises(MissionFileError) as info:
        read_plan(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path)) and what in msg and info.value.where == where


def test_plan_that_is_not_json_names_the_line(tmp_path):
    path = tmp_path / "broken.plan"
    path.write_text('{\n  "fileType": "Plan",\n  "mission": [,\n}\n')
    with pytest.raises(MissionFileError, match=r"broken.plan: line 3: not JSON"):
        read_mission(path)


@pytest.mark.parametrize(
    "body,where,what",
    [
        ("QGC WPL 100\n", "line 1", "not a QGC WPL 110 file"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\n", "line 2", "11 values"),
        ("QGC WPL 110\n0 1 0 16 0 0 0 0 47 8 0 1\n1 0 3 22 0 0 0 0 47 8 ten 1\n", "line 3", "z 'ten' is not a number"),
        ("QGC WPL 110\n0 1 0 16 0 0 0 0 47 8 0 1\n1 0 3.5 22 0 0 0 0 47 8 10 1\n", "line 3", "frame '3.5'"),
        ("QGC WPL 110\n# only a comment\n", "", "no items"),
    ],
)
def test_bad_waypoint_files_fail_in_one_line(tmp_path, body, where, what):
    path = tmp_path / "bad.waypoints"
    path.write_text(body)
    with pytest.raises(MissionFileError) as info:
        read_waypoints(path)
    assert "\n" not in str(info.value) and what in str(info.value) and info.value.where == where


def test_waypoints_as_mavproxy_writes_them(tmp_path):
    # mavwp's save: "%u\t%u\t%u\t%u\t%f..." with six decimals, comments allowed, Mission Planner's home command 0
    path = tmp_path / "mp.waypoints"
    path.write_text(
        "QGC WPL 110\n"
        "0\t1\t0\t0\t0.000000\t0.000000\t0.000000\t0.000000\t47.397742\t8.545594\t488.000000\t1\n"
        "# climb\n"
        "1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t10.000000\t1\n"
    )
    items = read_waypoints(path).items
    assert items[0].command == mavlink.MAV_CMD_NAV_WAYPOINT and items[0].current == 1 and items[0].z == 488.0
    assert items[0].x == 473977420 and items[1].z == 10.0 and items[1].frame == 3
    write_waypoints(tmp_path / "again.waypoints", items)
    assert same(read_waypoints(tmp_path / "again.waypoints").items, items)


def test_missing_file(tmp_path):
    with pytest.raises(MissionFileError, match="nope.plan: no such file"):
        read_mission(tmp_path / "nope.plan")
