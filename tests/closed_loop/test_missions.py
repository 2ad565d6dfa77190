"""AUTO missions on the in-process closed loop (sim clock only, no sockets): each item's altitude reached within
WP_ALT_ACC on the estimate, holds timed to the tick, jumps, speed changes, the end of a mission (landed or
LOITER), pauses and resumes, failsafes pre-empting, and AUTO's refusals."""

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pytest

from autopilot.core.flight import FlightState, Mode
from autopilot.core.mission import Cmd, Frame, Mission, MissionItem, MissionState
from autopilot.core.params import ParamSet
from gcs_scripts.mission_files import read_mission
from sim_bridge.batch.closed_loop import ClosedLoop

pytestmark = pytest.mark.closed_loop

REL = Frame.GLOBAL_RELATIVE_ALT_INT
HOME = MissionItem(0, Frame.GLOBAL_INT, Cmd.NAV_WAYPOINT)


def item(seq, cmd, z=0.0, p1=0.0, p2=0.0, frame=REL):
    return MissionItem(seq, frame, cmd, param1=p1, param2=p2, z=z)


def plan(*specs):
    """A checked mission of (cmd, z, p1, p2) specs after home."""
    items = [HOME] + [item(i + 1, *s) for i, s in enumerate(specs)]
    m, check = Mission.checked(items, 120.0)
    assert m is not None, check.reason
    return m


# The plan: takeoff 10 m, waypoint 15 m hold 3 s, loiter 5 s at 15 m, change to 8 m, waypoint hold 2 s, land.
SIX = (
    (Cmd.NAV_TAKEOFF, 10.0),
    (Cmd.NAV_WAYPOINT, 15.0, 3.0),
    (Cmd.NAV_LOITER_TIME, 15.0, 5.0),
    (Cmd.NAV_CONTINUE_AND_CHANGE_ALT, 8.0, 2.0),
    (Cmd.NAV_WAYPOINT, 8.0, 2.0),
    (Cmd.NAV_LAND,),
)


@dataclass
class Log:
    reached: list = field(default_factory=list)  # (seq, t, est_alt, true_alt)
    started: list = field(default_factory=list)  # (seq, t) when MISSION_CURRENT moved to seq
    states: list = field(default_factory=list)


def fly(cl, until, timeout_s, log=None):
    """Tick until ``until(cl)`` holds, logging reached items and current-item changes; returns the log."""
    log = log or Log()
    end = cl.time_s + timeout_s
    last = cl.core.mission_status
    while cl.time_s < end:
        out = cl.tick()
        for seq in cl.core.drain_reached():
            log.reached.append((seq, out.time_s, out.estimate.alt_m, cl.plant.alt_m))
        st = out.mission
        if st is not last:
            if st.seq != last.seq:
                log.started.append((st.seq, out.time_s))
            if st.state != last.state:
                log.states.append(st.state)
            last = st
        if until(cl):
            return log
    raise AssertionError(f"timed out after {timeout_s} s: {cl.core.mission_status}, mode {cl.core.mode.name}")


def landed(cl):
    return not cl.core.armed


def armed_on_ground(mission, params=None, seed=4):
    cl = ClosedLoop(params, seed=seed)
    assert cl.run_until(lambda o: not cl.core.prearm_failures(), 5.0)
    assert cl.core.set_mission(mission).ok
    assert cl.core.arm().ok
    return cl


def test_the_six_item_plan_is_flown_item_by_item_to_a_landing():
    mission = plan(*SIX)
    cl = armed_on_ground(mission)
    acc = cl.core.params["WP_ALT_ACC"]
    assert cl.core.mission_start().ok
    assert cl.core.mode == Mode.AUTO
    log = fly(cl, landed, 120.0)
    seqs = [r[0] for r in log.reached]
    assert seqs == [1, 2, 3, 4, 5, 6]
    alts = {1: 10.0, 2: 15.0, 3: 15.0, 4: 8.0, 5: 8.0}
    for seq, _t, est, true in log.reached:
        if seq in alts:
            assert abs(est - alts[seq]) <= acc, (seq, est)
            assert abs(true - alts[seq]) <= acc + 0.3, (seq, true)
    # Holds: from the item's reached event to the next item becoming current, within one tick.
    t_reached = {r[0]: r[1] for r in log.reached}
    t_started = dict(log.started)
    for seq, hold in ((2, 3.0), (3, 5.0), (5, 2.0)):
        assert abs((t_started[seq + 1] - t_reached[seq]) - hold) <= cl.dt_s + 1e-9, seq
    assert (t_started[5] - t_reached[4]) <= cl.dt_s + 1e-9  # no hold on a change of altitude
    assert cl.core.mission_status.state == MissionState.COMPLETE
    assert cl.core.state == FlightState.ON_GROUND and cl.plant.alt_m == 0.0
    assert cl.core.mode == Mode.GUIDED  # landed: back to the armable mode, as after LAND
    # Altitudes between items move on the shaped reference: never faster than its limits.
    a = cl.trace.arrays()
    assert a["ref_climb"].max() <= cl.core.ref_limits.climb_max_mps + 1e-9


def test_auto_from_the_ground_needs_a_takeoff_item_and_a_mission():
    cl = armed_on_ground(plan((Cmd.NAV_WAYPOINT, 10.0), (Cmd.NAV_LAND,)))
    res = cl.core.set_mode(Mode.AUTO)
    assert not res.ok and res.reason == "Auto: Missing Takeoff Cmd"
    assert cl.core.mission_start().reason == "Auto: Missing Takeoff Cmd"
    assert cl.core.mode == Mode.GUIDED
    assert cl.core.clear_mission().ok
    assert cl.core.set_mode(Mode.AUTO).reason == "AUTO: no mission"
    assert cl.core.mission_status.state == MissionState.NO_MISSION


def test_auto_may_be_selected_disarmed_but_not_armed_in():
    cl = ClosedLoop(seed=2)
    assert cl.run_until(lambda o: not cl.core.prearm_failures(), 5.0)
    cl.core.set_mission(plan(*SIX))
    assert cl.core.set_mode(Mode.AUTO).ok
    res = cl.core.arm()
    assert not res.ok and "AUTO is not armable" in res.reason
    assert cl.core.mission_status.state == MissionState.NOT_STARTED
    assert not cl.core.mission_start().ok  # disarmed: arm in GUIDED first


def test_a_mode_change_pauses_and_auto_resumes_at_the_current_item():
    cl = armed_on_ground(plan((Cmd.NAV_TAKEOFF, 5.0), (Cmd.NAV_LOITER_UNLIM, 12.0), (Cmd.NAV_LAND,)))
    cl.core.mission_start()
    fly(cl, lambda c: c.core.mission_status.seq == 2 and c.plant.alt_m > 8.0, 60.0)
    assert cl.core.set_mode(Mode.LOITER).ok
    assert cl.core.mission_status.state == MissionState.PAUSED
    cl.run_for(10.0)
    held = cl.plant.alt_m
    assert 8.0 < held < 12.5 and abs(cl.last.estimate.climb_mps) < 0.2  # LOITER stopped the climb
    assert cl.core.set_mode(Mode.AUTO).ok
    assert cl.core.mission_status.seq == 2 and cl.core.mission_status.state == MissionState.ACTIVE
    log = fly(cl, lambda c: abs(c.plant.alt_m - 12.0) < 0.1, 30.0)
    assert [r[0] for r in log.reached] == [2]
    cl.run_for(20.0)  # NAV_LOITER_UNLIM holds until the current item changes
    assert cl.core.mission_status.seq == 2 and abs(cl.plant.alt_m - 12.0) < 0.3
    assert cl.core.set_mission_current(3).ok
    fly(cl, landed, 60.0)
    assert cl.core.mission_status.state == MissionState.COMPLETE


def test_do_jump_repeats_a_span_its_count_of_times():
    # 1 takeoff 4 m, 2 waypoint 8 m, 3 waypoint 4 m, 4 jump to 2 twice, 5 land.
    mission = plan(
        (Cmd.NAV_TAKEOFF, 4.0),
        (Cmd.NAV_WAYPOINT, 8.0),
        (Cmd.NAV_WAYPOINT, 4.0),
        (Cmd.DO_JUMP, 0.0, 2.0, 2.0),
        (Cmd.NAV_LAND,),
    )
    cl = armed_on_ground(mission)
    cl.core.mission_start()
    log = fly(cl, landed, 200.0)
    seqs = [r[0] for r in log.reached]
    assert seqs == [1, 2, 3, 4, 2, 3, 4, 2, 3, 4, 5]
    a = cl.trace.arrays()
    # Three visits to 8 m: three separate peaks above 7.5 m.
    high = a["alt"] > 7.5
    assert int(np.count_nonzero(high[1:] & ~high[:-1])) == 3


def test_do_change_speed_sets_the_climb_and_descent_rates_for_the_rest_of_the_mission():
    mission = plan(
        (Cmd.NAV_TAKEOFF, 3.0),
        (Cmd.DO_CHANGE_SPEED, 0.0, 2.0, 1.0),  # climb at 1 m/s
        (Cmd.DO_CHANGE_SPEED, 0.0, 3.0, 0.5),  # sink at 0.5 m/s
        (Cmd.NAV_WAYPOINT, 13.0),
        (Cmd.NAV_WAYPOINT, 9.0),
        (Cmd.NAV_LAND,),
    )
    cl = armed_on_ground(mission)
    cl.core.mission_start()
    log = fly(cl, lambda c: c.core.mission_status.seq == 4, 60.0)
    k0 = len(cl.trace.t)
    fly(cl, landed, 120.0, log)
    ref = cl.trace.arrays()["ref_climb"][k0:]
    assert ref.max() == pytest.approx(1.0, abs=1e-6)
    assert ref.min() >= -0.5 - 1e-6
    assert ref.min() == pytest.approx(-0.5, abs=1e-6)


def test_a_mission_without_a_landing_ends_holding_in_loiter():
    cl = armed_on_ground(plan((Cmd.NAV_TAKEOFF, 6.0), (Cmd.CONDITION_DELAY, 0.0, 2.0), (Cmd.NAV_WAYPOINT, 9.0)))
    cl.core.mission_start()
    log = fly(cl, lambda c: c.core.mode != Mode.AUTO, 60.0)
    assert cl.core.mode == Mode.LOITER and cl.core.mission_status.state == MissionState.COMPLETE
    t_reached, t_started = {r[0]: r[1] for r in log.reached}, dict(log.started)
    assert abs((t_started[3] - t_reached[2]) - 2.0) <= cl.dt_s + 1e-9  # the delay, timed to the tick
    cl.run_for(15.0)
    assert abs(cl.plant.alt_m - 9.0) < 0.3 and cl.core.armed
    # AUTO again starts the completed mission over: in the air, its takeoff item completes at once.
    assert cl.core.set_mode(Mode.AUTO).ok and cl.core.mission_status.seq == 1


def test_return_to_launch_item_climbs_to_rtl_alt_loiters_and_lands():
    params = ParamSet()
    params.set("RTL_ALT", 1200)
    params.set("RTL_LOIT_TIME", 2000)
    cl = armed_on_ground(plan((Cmd.NAV_TAKEOFF, 5.0), (Cmd.NAV_RETURN_TO_LAUNCH,)), params)
    cl.core.mission_start()
    log = fly(cl, landed, 120.0)
    assert [r[0] for r in log.reached] == [1, 2]
    assert cl.trace.arrays()["alt"].max() == pytest.approx(12.0, abs=0.4)
    assert cl.core.mission_status.state == MissionState.COMPLETE and cl.plant.alt_m == 0.0


def test_amsl_frames_are_converted_by_the_home_altitude():
    cl = ClosedLoop(seed=6)
    assert cl.run_until(lambda o: not cl.core.prearm_failures(), 5.0)
    home = cl.core.home_amsl_m
    items = [
        HOME,
        item(1, Cmd.NAV_TAKEOFF, home + 7.0, frame=Frame.GLOBAL_INT),
        item(2, Cmd.NAV_LOITER_TIME, home + 11.0, 3.0, frame=Frame.GLOBAL),
        item(3, Cmd.NAV_LAND),
    ]
    m, _ = Mission.checked(items, 120.0)
    cl.core.set_mission(m)
    cl.core.arm()
    cl.core.mission_start()
    log = fly(cl, landed, 90.0)
    est = {r[0]: r[2] for r in log.reached}
    assert est[1] == pytest.approx(7.0, abs=0.3) and est[2] == pytest.approx(11.0, abs=0.3)


def test_a_failsafe_pre_empts_the_mission():
    cl = armed_on_ground(plan(*SIX))
    cl.core.mission_start()
    fly(cl, lambda c: c.core.mission_status.seq == 3, 60.0)
    cl.core.gcs_lost(5)  # FS_GCS_ENABLE 5: LAND
    assert cl.core.mode == Mode.LAND and cl.core.mission_status.state == MissionState.PAUSED
    fly(cl, landed, 60.0)
    assert cl.core.mission_status.state == MissionState.PAUSED and cl.core.mission_status.seq == 3


def test_mission_start_first_and_last_items():
    mission = plan((Cmd.NAV_TAKEOFF, 4.0), (Cmd.NAV_WAYPOINT, 6.0), (Cmd.NAV_WAYPOINT, 9.0), (Cmd.NAV_WAYPOINT, 12.0))
    cl = armed_on_ground(mission)
    assert not cl.core.mission_start(3, 2).ok  # last before first
    assert not cl.core.mission_start(0, 9).ok
    assert cl.core.mission_start(0, 3).ok
    log = fly(cl, lambda c: c.core.mode != Mode.AUTO, 60.0)
    assert [r[0] for r in log.reached] == [1, 2, 3]
    assert cl.core.mode == Mode.LOITER


def test_a_new_mission_uploaded_in_flight_replaces_the_old_one_at_the_current_item():
    cl = armed_on_ground(plan((Cmd.NAV_TAKEOFF, 5.0), (Cmd.NAV_LOITER_UNLIM, 6.0)))
    cl.core.mission_start()
    fly(cl, lambda c: c.core.mission_status.seq == 2, 60.0)
    res = cl.core.clear_mission()
    assert not res.ok and "AUTO" in res.reason and cl.core.mission.total == 2  # refused in AUTO, mission kept
    new = plan((Cmd.NAV_TAKEOFF, 5.0), (Cmd.NAV_WAYPOINT, 9.0), (Cmd.NAV_LAND,))
    assert cl.core.set_mission(new).ok
    assert cl.core.mission_status.opaque_id == new.opaque_id
    log = fly(cl, landed, 90.0)
    assert [r[0] for r in log.reached] == [2, 3]
    assert cl.trace.arrays()["alt"].max() == pytest.approx(9.0, abs=0.4)
    assert cl.core.mode == Mode.GUIDED and cl.core.clear_mission().ok


def test_mission_current_says_whether_auto_is_flying():
    cl = armed_on_ground(plan((Cmd.NAV_TAKEOFF, 3.0), (Cmd.NAV_LAND,)))
    assert cl.core.mission_status.mode == 2  # suspended: not in AUTO
    cl.core.mission_start()
    assert cl.core.mission_status.mode == 1 and cl.last.mission is not cl.core.mission_status
    fly(cl, landed, 60.0)
    assert cl.core.mode == Mode.GUIDED and cl.core.mission_status.mode == 2
    assert cl.last.mission is cl.core.mission_status  # the outputs carry the record as it is now


EXAMPLES = sorted((Path(__file__).parents[2] / "examples" / "missions").glob("*.*"))


def core_mission(path):
    """An example file read as the ground station reads it, handed to the core as the mission service would."""
    items = [MissionItem(**asdict(it)) for it in read_mission(path).items]
    m, check = Mission.checked(items, 120.0)
    assert m is not None, f"{path.name}: {check.reason}"
    return m


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_each_example_mission_flies_to_its_end(path):
    mission = core_mission(path)
    cl = armed_on_ground(mission, seed=8)
    acc = cl.core.params["WP_ALT_ACC"]
    assert cl.core.mission_start().ok, path.name
    log = fly(cl, lambda c: c.core.mission_status.state == MissionState.COMPLETE and not c.core.armed, 300.0)
    items = mission.items
    nav = [it.seq for it in items[1:] if it.command < 100 or it.command == Cmd.CONDITION_DELAY]
    reached = [r[0] for r in log.reached]
    assert set(nav) <= set(reached), (path.name, reached)
    t_reached, started = {}, {}
    for seq, t, est, _true in log.reached:
        it = items[seq]
        if it.command in (Cmd.NAV_WAYPOINT, Cmd.NAV_TAKEOFF, Cmd.NAV_LOITER_TIME, Cmd.NAV_LOITER_TO_ALT):
            assert abs(est - it.z) <= acc, (path.name, seq, est)
        t_reached.setdefault(seq, t)
    for seq, t in log.started:
        started.setdefault(seq, t)
    for it in items[1:]:
        hold = it.param1 if it.command in (Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_TIME, Cmd.CONDITION_DELAY) else 0.0
        nxt = it.seq + 1
        if hold and it.seq in t_reached and nxt in started:
            assert abs((started[nxt] - t_reached[it.seq]) - hold) <= cl.dt_s + 1e-9, (path.name, it.seq)
    assert cl.plant.alt_m == 0.0 and cl.core.mode == Mode.GUIDED
    jumps = [it for it in items if it.command == Cmd.DO_JUMP]
    for j in jumps:  # each DO_JUMP taken its count of times: its target reached 1 + repeat times
        assert reached.count(int(j.param1)) == 1 + int(j.param2), (path.name, reached)


def test_nav_delay_holds_like_condition_delay():
    cl = armed_on_ground(
        plan((Cmd.NAV_TAKEOFF, 5.0), (Cmd.NAV_WAYPOINT, 7.0), (Cmd.NAV_DELAY, 0.0, 4.0), (Cmd.NAV_LAND,))
    )
    cl.core.mission_start()
    log = fly(cl, landed, 90.0)
    t_reached, t_started = {r[0]: r[1] for r in log.reached}, dict(log.started)
    assert abs((t_started[4] - t_reached[3]) - 4.0) <= cl.dt_s + 1e-9
    a = cl.trace.arrays()
    k = int(round(t_reached[3] / cl.dt_s))
    assert np.abs(a["alt"][k : k + 300] - 7.0).max() < 0.35  # held at the waypoint's altitude meanwhile
