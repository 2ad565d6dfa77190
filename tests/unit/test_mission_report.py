"""Mission figures from a .tlog (analyze, plot) and the progress estimate of ``vtol-gcs mission start``.

The tlog is written here, message by message (8-byte big-endian µs timestamp, then the frame, as pymavlink's
logs are): a vehicle climbing at 1 m/s to 10 m, then 15 m, holding, with the mission events a vehicle sends.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_scripts.commands import analyze, plot
from gcs_scripts.logread import read_tlog
from gcs_scripts.mission_files import read_plan
from gcs_scripts.mission_flight import MissionTracker, progress_line, time_left_s
from gcs_scripts.mission_report import mission_report, report_table

pytestmark = pytest.mark.unit

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "missions"
EPOCH_S = 1_700_000_000.0
RATES = {"ALT_CLIMB_MAX": 2.0, "ALT_SINK_MAX": 1.0, "LAND_SPEED": 50.0, "RTL_ALT": 1500.0, "RTL_LOIT_TIME": 5000.0}


def alt_at(t: float) -> float:
    """10 m at t = 10 s, 15 m at t = 15 s, held."""
    return min(t, 15.0)


def write_tlog(path: Path) -> None:
    veh = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    out = bytearray()

    def put(mav, msg, t_s):
        out.extend(struct.pack(">Q", int((EPOCH_S + t_s) * 1e6)) + msg.pack(mav))

    items = read_plan(EXAMPLES / "six_items.plan").items
    put(gcs, gcs.mission_count_encode(1, 1, len(items)), 0.0)
    for it in items:
        msg = gcs.mission_item_int_encode(
            1, 1, it.seq, it.frame, it.command, 0, 1, *it.params, it.x, it.y, it.z, 0
        )  # fmt: skip
        put(gcs, msg, 0.0)
    events = {10.0: ("reached", 1), 10.02: ("current", 2), 15.0: ("reached", 2), 18.02: ("current", 3)}
    for k in range(0, 220):
        t = k * 0.1
        t_ms = int(round(t * 1000))
        put(veh, veh.heartbeat_encode(2, 3, 129, 3, 4), t)
        put(veh, veh.altitude_encode(t_ms * 1000, alt_at(t), 0, 0, 0, 0, 0), t)
        put(veh, veh.local_position_ned_encode(t_ms, 0, 0, -alt_at(t), 0, 0, -1.0 if t < 15 else 0.0), t)
        put(veh, veh.extended_sys_state_encode(0, mavlink.MAV_LANDED_STATE_IN_AIR if t > 0.5 else 3), t)
        seq = 1 if t < 10.02 else 2 if t < 18.02 else 3
        put(veh, veh.mission_current_encode(seq, 6, mavlink.MISSION_STATE_ACTIVE), t)
        for te, (kind, s) in events.items():
            if abs(te - t) < 0.05:
                if kind == "reached":
                    put(veh, veh.mission_item_reached_encode(s), te)
                else:
                    put(veh, veh.mission_current_encode(s, 6, mavlink.MISSION_STATE_ACTIVE), te)
    path.write_bytes(bytes(out))


@pytest.fixture
def tlog(tmp_path) -> Path:
    path = tmp_path / "mission.tlog"
    write_tlog(path)
    return path


def test_report_gives_target_error_and_hold_of_each_item(tlog):
    log = read_tlog(tlog)
    assert [s for _t, s in log.mission.reached] == [1, 2] and len(log.mission.items) == 7
    rep = mission_report(log)
    first, second = rep["reached"]
    assert first["command"] == "NAV_TAKEOFF" and first["target_alt_m"] == 10.0 and first["target_from"] == "item"
    assert first["reached_at_s"] == pytest.approx(10.0, abs=1e-6) and abs(first["est_err_m"]) < 0.05
    assert first["hold_s"] == pytest.approx(0.02, abs=1e-3)
    assert second["target_alt_m"] == 15.0 and second["hold_asked_s"] == 3.0
    assert second["hold_s"] == pytest.approx(3.02, abs=1e-3)
    table = report_table(rep)
    assert "NAV_WAYPOINT" in table and "3.02" in table


def test_analyze_and_plot_show_the_items(tlog, tmp_path):
    import argparse
    import io
    import json

    from gcs_scripts import cli_support

    out = io.StringIO()
    args = argparse.Namespace(log=tlog, target=None, band=2.0, check=False, min_hold=0.0, json=True)
    assert cli_support.execute("analyze", args, analyze.run, out=out, err=io.StringIO()) == 0
    data = json.loads(out.getvalue())
    assert [r["seq"] for r in data["mission"]["reached"]] == [1, 2]
    drawn = plot.plot_log(read_tlog(tlog), tmp_path / "m.png")
    assert "mission items reached" in drawn["panels"]["altitude"] and (tmp_path / "m.png").stat().st_size > 0


def test_time_left_follows_items_holds_and_jumps():
    items = read_plan(EXAMPLES / "six_items.plan").items
    tr = MissionTracker(items, seq=1, total=6, state=mavlink.MISSION_STATE_ACTIVE, alt_m=0.0, t_s=0.0)
    # 10 m up at 2, 5 up at 2, holds 3 + 5, 7 down at 1, hold 2, 8 down at LAND_SPEED 0.5
    assert time_left_s(tr, RATES) == pytest.approx(5 + 2.5 + 3 + 5 + 7 + 2 + 16)
    assert "item 1/6 NAV_TAKEOFF" in progress_line(tr, RATES, "AUTO")
    tr.seq, tr.alt_m, tr.t_s, tr.reached = 2, 15.0, 20.0, [(2, 19.0, 15.0)]
    assert time_left_s(tr, RATES) == pytest.approx(2 + 5 + 7 + 2 + 16)  # 1 s of the 3 s hold done
    loop = read_plan(EXAMPLES / "do_jump_loop.plan").items  # 4, 6 h1, 8 h1, jump to 2 twice, land
    tr = MissionTracker(loop, seq=2, total=5, state=mavlink.MISSION_STATE_ACTIVE, alt_m=4.0, t_s=0.0)
    one_lap = 2 / 2 + 1 + 2 / 2 + 1
    again = 2 / 1 + 1 + 2 / 2 + 1  # 8 -> 6 down, hold, up, hold
    assert time_left_s(tr, RATES) == pytest.approx(one_lap + 2 * again + 16)
    tr.on_message(mavlink.MAVLink_mission_current_message(3, 5, 3, 0))
    tr.on_message(mavlink.MAVLink_mission_current_message(2, 5, 3, 0))  # jumped back once
    assert tr.jumps_seen == {4: 1}


def test_mission_checks_hold_each_item_to_wp_alt_acc_and_its_hold(tlog):
    from gcs_scripts.mission_report import mission_checks

    rep = mission_report(read_tlog(tlog))
    rows = {c["name"]: c for c in mission_checks(rep, 0.1, 0.01)}
    assert rows["item1_est_err_m"]["ok"] and rows["item2_est_err_m"]["ok"]
    assert not rows["item2_hold_s"]["ok"]  # held 3.02 s for 3 s asked: more than a tick over
    assert all(c["ok"] for c in mission_checks(rep, 0.1, 0.05))
    table = report_table(rep, mission_checks(rep, 0.1, 0.01))
    assert "FAIL item2_hold_s" in table and table.count(" ok") == 1
    assert not mission_checks(rep, float("nan"), 0.01)[0]["ok"]


def test_move_time_is_the_shaped_references_trapezoid():
    from gcs_scripts.mission_flight import move_s

    assert move_s(10.0, 2.5, 2.5) == pytest.approx(10.0 / 2.5 + 1.0)  # 1 s lost speeding up and slowing down
    assert move_s(1.0, 2.5, 2.5) == pytest.approx(2.0 * (1.0 / 2.5) ** 0.5)  # too short to reach 2.5 m/s
    assert move_s(3.0, 1.5, float("inf")) == pytest.approx(2.0) and move_s(0.0, 1.0, 1.0) == 0.0
