"""The flight modes, RTL's sequence, the mission runner and the mode selector alone (autopilot.core.modes, .rtl,
.auto, .mode_select), on made-up estimates and a tick clock: no filter, no plant."""

import pytest

from autopilot.core.auto import MissionRunner
from autopilot.core.estimator import Estimate
from autopilot.core.events import Events
from autopilot.core.flight import FlightCore
from autopilot.core.landed import LandedState
from autopilot.core.mission import MISSION_MODE_ACTIVE, Cmd, Frame, Mission, MissionItem, MissionState
from autopilot.core.mode_select import ModeSelector
from autopilot.core.mode_table import ARDUCOPTER_MODES, ModeEntry, ModeTable
from autopilot.core.model import VehicleModel
from autopilot.core.modes import BRAKE_LIMITS
from autopilot.core.offboard import OffboardTarget
from autopilot.core.params import ParamSet
from autopilot.core.pilot import PilotStick
from autopilot.core.pos_control import MIN_HOLD_ALT_M, PosControl
from autopilot.core.records import FS_BARO, FlightState, Mode
from autopilot.core.reference import stopping_point
from autopilot.core.rtl import CLIMB, LOITER, NONE, RtlSequence
from autopilot.core.steering import Steering

pytestmark = pytest.mark.unit

DT = 0.01
IN_AIR, ON_GROUND, LANDING, TAKEOFF = (FlightState.IN_AIR, FlightState.ON_GROUND, FlightState.LANDING,
                                       FlightState.TAKEOFF)  # fmt: skip


class Vehicle:
    """The parts a mode steers, wired as the core wires them, and the selector."""

    def __init__(self, **params: float) -> None:
        self.events = Events()
        self.params = ParamSet(params)
        self.pos = PosControl(VehicleModel.from_params(self.params), self.params)
        self.landed = LandedState(self.events)
        self.steer = Steering(self.pos, self.landed, self.events, self.params, PilotStick(), OffboardTarget())
        self.rtl = RtlSequence(self.steer)
        self.runner = MissionRunner(self.steer, self.rtl)
        self.modes = ModeSelector(self.steer, self.rtl, self.runner, ARDUCOPTER_MODES)

    def select(self, mode: Mode, est: Estimate, armed: bool = True, baro_lost: int = 0):
        return self.modes.select(mode, armed, est, self.landed.state, 0.0, baro_lost)

    def texts(self) -> list[str]:
        return [t for _s, t in self.events.drain()]


def est(alt_m: float, climb_mps: float = 0.0) -> Estimate:
    return Estimate(alt_m, climb_mps, 0.01, 0.01, True)


def flying(alt_m: float = 10.0, **params: float) -> Vehicle:
    v = Vehicle(**params)
    v.landed.set_state(IN_AIR)
    v.pos.restart(alt_m)
    v.pos.set_target(alt_m)
    return v


@pytest.mark.parametrize(("mode", "limits"), [(Mode.LOITER, None), (Mode.BRAKE, BRAKE_LIMITS)])
def test_loiter_and_brake_stop_where_their_limits_stop_a_climb(mode, limits):
    v = flying()
    result, then = v.select(mode, est(10.0, 2.0))
    assert result.ok and then is None and v.modes.mode == mode and v.landed.state == IN_AIR
    assert v.pos.target() == stopping_point(10.0, 2.0, limits or v.pos.limits) > 10.0
    assert v.texts() == [f"Mode {mode.name}"]


def test_brake_stops_sooner_than_loiter():
    loiter, brake = flying(), flying()
    loiter.select(Mode.LOITER, est(10.0, 2.0))
    brake.select(Mode.BRAKE, est(10.0, 2.0))
    assert 10.0 < brake.pos.target() < loiter.pos.target()


def test_alt_hold_holds_where_it_is_and_not_below_the_minimum():
    v = flying()
    v.select(Mode.ALT_HOLD, est(7.25, -1.0))
    assert v.pos.target() == 7.25
    low = flying()
    low.select(Mode.ALT_HOLD, est(0.2, 0.0))
    assert low.pos.target() == MIN_HOLD_ALT_M


def test_land_starts_a_descent_in_the_air_and_only_changes_the_mode_on_the_ground():
    v = flying()
    v.select(Mode.LAND, est(10.0))
    assert v.landed.state == LANDING
    ground = Vehicle()
    assert ground.select(Mode.LAND, est(0.0), armed=False)[0].ok and ground.landed.state == ON_GROUND


def test_guided_from_a_descent_holds_in_the_air():
    v = flying()
    v.select(Mode.LAND, est(10.0))
    v.select(Mode.GUIDED, est(6.0, -0.5))
    assert v.landed.state == IN_AIR and v.pos.target() == 6.0


def test_modes_that_hold_an_altitude_are_refused_without_the_barometer():
    v = flying()
    for mode in (Mode.LOITER, Mode.BRAKE, Mode.RTL, Mode.AUTO):
        result, _ = v.select(mode, est(10.0), baro_lost=FS_BARO)
        assert not result.ok and v.modes.mode == Mode.GUIDED
    assert not v.select(Mode.AUTO, est(10.0), baro_lost=FS_BARO)[0].reason.endswith("(baro lost)")  # no mission
    assert v.select(Mode.LAND, est(10.0), baro_lost=FS_BARO)[0].ok


def test_a_forced_change_is_not_announced_and_runs_no_enter():
    v = flying()
    v.modes.force(Mode.LAND)
    assert v.modes.mode == Mode.LAND and v.landed.state == IN_AIR and not v.texts()


def run_rtl(v: Vehicle, seconds: float) -> list:
    """Fly the RTL sequence with an estimate that follows the reference exactly."""
    phases, e = [], est(v.pos.target())
    for _ in range(round(seconds / DT)):
        sp, _u, _terms = v.pos.fly(e, DT, 0.0, 0, None, 0.0)
        e = est(sp.alt_m, sp.climb_mps)
        if v.rtl.returning():
            v.rtl.update(e, v.landed.state, DT)
        phases.append(v.rtl.phase)
    return phases


def test_rtl_climbs_to_rtl_alt_loiters_its_time_then_lands():
    v = flying(5.0, RTL_ALT=1200.0, RTL_LOIT_TIME=2000.0)
    result, _ = v.select(Mode.RTL, est(5.0))
    assert result.ok and v.rtl.phase == CLIMB and v.pos.target() == 12.0
    assert v.texts() == ["Mode RTL", "RTL: returning at 12.0 m"]
    phases = run_rtl(v, 20.0)
    loiter_at, none_at = phases.index(LOITER), phases.index(NONE)
    assert none_at - loiter_at == pytest.approx(2.0 / DT, abs=1)  # RTL_LOIT_TIME
    assert v.landed.state == LANDING and v.texts() == ["RTL: landing"]


def test_rtl_above_rtl_alt_returns_where_it_can_stop():
    v = flying(20.0, RTL_ALT=1200.0)
    v.select(Mode.RTL, est(20.0, 1.0))
    assert v.pos.target() == stopping_point(20.0, 1.0, v.pos.limits)


def test_leaving_rtl_or_a_state_change_ends_the_sequence():
    v = flying(5.0)
    v.select(Mode.RTL, est(5.0))
    v.select(Mode.GUIDED, est(5.0))
    assert v.rtl.phase == NONE
    v.select(Mode.RTL, est(5.0))
    v.rtl.update(est(5.0), LANDING, DT)
    assert v.rtl.phase == NONE


def mission(*specs: tuple) -> Mission:
    items = [MissionItem(0, Frame.GLOBAL_INT, Cmd.NAV_WAYPOINT)]
    for n, (cmd, z, p1) in enumerate(specs, start=1):
        items.append(MissionItem(n, Frame.GLOBAL_RELATIVE_ALT_INT, cmd, param1=p1, z=z))
    m, check = Mission.checked(items, 120.0)
    assert m is not None, check.reason
    return m


def test_the_runner_takes_off_reaches_holds_and_lands():
    v = Vehicle()
    v.runner.set_mission(mission((Cmd.NAV_TAKEOFF, 5.0, 0.0), (Cmd.NAV_WAYPOINT, 8.0, 1.0), (Cmd.NAV_LAND, 0.0, 0.0)),
                         est(0.0), ON_GROUND, 0.0)  # fmt: skip
    assert v.runner.refusal(True, ON_GROUND) == ""
    assert v.runner.enter(True, est(0.0), ON_GROUND, 0.0) is None
    assert v.landed.state == TAKEOFF and v.pos.target() == 5.0 and v.runner.status.state == MissionState.ACTIVE
    assert v.runner.update(est(4.0), TAKEOFF, True, DT, 0.0) is None and not v.runner.drain_reached()
    v.landed.set_state(IN_AIR)  # as the landed state does once the takeoff is complete
    v.runner.update(est(4.9), IN_AIR, True, DT, 0.0)  # within WP_ALT_ACC: reached, no hold: the waypoint next
    assert v.runner.drain_reached() == [1] and v.pos.target() == 8.0
    v.runner.update(est(8.0), IN_AIR, True, DT, 0.0)
    assert v.runner.drain_reached() == [2] and v.landed.state == IN_AIR
    for _ in range(99):
        v.runner.update(est(8.0), IN_AIR, True, DT, 0.0)
    assert v.landed.state == IN_AIR  # the waypoint's 1 s hold: 100 ticks
    v.runner.update(est(8.0), IN_AIR, True, DT, 0.0)
    assert v.landed.state == LANDING
    v.runner.touchdown(LANDING)
    assert v.runner.drain_reached() == [3] and v.runner.status.state == MissionState.COMPLETE
    assert "Mission complete" in v.texts()


def test_a_mission_ending_in_the_air_asks_for_loiter():
    v = Vehicle()
    v.runner.set_mission(mission((Cmd.NAV_TAKEOFF, 5.0, 0.0), (Cmd.NAV_WAYPOINT, 6.0, 0.0)), est(0.0), ON_GROUND,
                         0.0)  # fmt: skip
    v.modes.select(Mode.AUTO, True, est(0.0), ON_GROUND, 0.0, 0)
    v.runner.update(est(5.0), IN_AIR, True, DT, 0.0)
    assert v.runner.update(est(6.0), IN_AIR, True, DT, 0.0) == Mode.LOITER
    assert v.runner.status.state == MissionState.COMPLETE and not v.runner.flying()


def test_auto_armed_on_the_ground_needs_a_takeoff_first():
    v = Vehicle()
    v.runner.set_mission(
        mission(
            (Cmd.NAV_WAYPOINT, 6.0, 0.0),
        ),
        est(0.0),
        ON_GROUND,
        0.0,
    )
    result, _ = v.select(Mode.AUTO, est(0.0))
    assert not result.ok and result.reason == "Auto: Missing Takeoff Cmd"
    assert v.select(Mode.AUTO, est(0.0), armed=False)[0].ok  # disarmed it may be selected
    # In AUTO, waiting for MISSION_START: nothing flown yet.
    assert not v.runner.flying() and v.runner.status.mode == MISSION_MODE_ACTIVE
    assert v.runner.status.state == MissionState.NOT_STARTED and v.landed.state == ON_GROUND


def test_a_second_identity_is_another_table_over_the_same_modes():
    other = ModeTable("other", (ModeEntry(1, "ALTCTL", Mode.ALT_HOLD), ModeEntry(3, "POSCTL", Mode.LOITER),
                                ModeEntry(7, "OFFBOARD", Mode.GUIDED)))  # fmt: skip
    core = FlightCore(modes=other)
    assert core.set_mode(3).ok and core.mode == Mode.LOITER
    assert [t for _s, t in core.drain_events()] == ["Mode POSCTL"]
    assert not core.set_mode(int(Mode.LOITER)).ok  # ArduCopter's 5 is not a number of this identity
    assert not core.set_mode(17).ok and core.mode == Mode.LOITER
