"""The altitude fence part (autopilot/core/fence.py) on its own: ArduCopter's breach rules, actions, refusals,
pre-arm checks and SYS_STATUS bits, with no flight core around it."""

from __future__ import annotations

import math

import pytest

from autopilot.core.events import Events
from autopilot.core.failsafes import DISARM, NONE, FailsafeAction
from autopilot.core.fence import Fence, item_check, names, safe_ceiling_m
from autopilot.core.mission import Cmd, Frame, MissionItem, Result
from autopilot.core.params import ParamSet
from autopilot.core.records import FS_FENCE, FlightState, Mode

pytestmark = pytest.mark.unit

IN_AIR, LANDING, ON_GROUND = FlightState.IN_AIR, FlightState.LANDING, FlightState.ON_GROUND
ON = {"FENCE_ENABLE": 1, "FENCE_ALT_MAX": 20.0}


def fence(**values: float) -> tuple[Fence, Events, ParamSet]:
    events, params = Events(), ParamSet(values)
    return Fence(events, params), events, params


def texts(events: Events) -> list[str]:
    return [t for _s, t in events.drain()]


def test_arducopter_defaults_leave_the_fence_off_and_every_altitude_allowed():
    f, events, _p = fence()
    assert not f.enabled and f.bits == 0
    assert f.target_refusal(5000.0) == "" and f.prearm_failures() == []
    assert f.sys_status() == (True, False)  # FENCE_TYPE 7 configures it: present, not enabled (AC_Fence)
    assert math.isinf(safe_ceiling_m(ParamSet()))


def test_a_climb_through_the_ceiling_is_one_breach_until_it_goes_20_m_further_then_clears_below():
    f, events, _p = fence(**ON)
    assert f.enabled and f.check(19.9, True, IN_AIR) == NONE and f.bits == 0
    assert f.check(20.0, True, IN_AIR) == FailsafeAction(Mode.RTL)  # at the ceiling is outside (AC_Fence: >=)
    assert texts(events) == ["Max Alt fence breached"] and f.bits == FS_FENCE
    assert f.check(39.9, True, IN_AIR) == NONE  # the same breach
    assert f.check(40.0, True, IN_AIR) == FailsafeAction(Mode.RTL)  # past the backup fence, 20 m above the breach
    assert texts(events) == ["Max Alt fence breached"]
    assert f.check(19.0, True, IN_AIR) == NONE and f.bits == 0
    assert texts(events) == ["Fence breach cleared"]
    assert f.check(20.5, True, IN_AIR) == FailsafeAction(Mode.RTL)  # a new breach once cleared


@pytest.mark.parametrize(
    "action, expected",
    [(0, NONE), (1, FailsafeAction(Mode.RTL)), (2, FailsafeAction(Mode.LAND)), (3, FailsafeAction(Mode.RTL)),
     (4, FailsafeAction(Mode.BRAKE)), (5, FailsafeAction(Mode.LAND))],
)  # fmt: skip
def test_fence_action_chooses_the_mode_as_arducopter(action, expected):
    f, events, _p = fence(**ON, FENCE_ACTION=action)
    assert f.check(21.0, True, IN_AIR) == expected
    assert texts(events) == ["Max Alt fence breached"] and f.bits == FS_FENCE  # reported whatever the action


def test_more_than_100_m_outside_lands_whatever_the_action():
    f, _e, _p = fence(**ON, FENCE_ACTION=4)
    assert f.check(120.5, True, IN_AIR) == FailsafeAction(Mode.LAND)


def test_landed_a_breach_disarms_and_disarmed_it_is_only_recorded():
    f, events, _p = fence(**ON)
    assert f.check(25.0, True, ON_GROUND) == DISARM
    assert texts(events) == []  # ArduCopter says nothing when land_complete
    g, events, _p = fence(**ON)
    assert g.check(25.0, False, IN_AIR) == NONE and g.bits == FS_FENCE
    assert texts(events) == [] and g.prearm_failures() == ["Vehicle breaching Max Alt fence"]


def test_the_floor_arms_itself_once_reached_breaches_below_and_is_off_while_landing():
    f, events, _p = fence(FENCE_ENABLE=1, FENCE_TYPE=9, FENCE_ALT_MIN=5.0, FENCE_MARGIN=2.0)
    assert f.check(3.0, True, IN_AIR) == NONE and f.target_refusal(1.0) == ""  # not reached yet: not on
    assert f.check(6.9, True, IN_AIR) == NONE and texts(events) == []
    assert f.check(7.0, True, IN_AIR) == NONE and texts(events) == ["Min Alt fence enabled (auto enable)"]
    assert f.target_refusal(4.0) == "altitude 4.0 m below the fence (FENCE_ALT_MIN 5 m)"
    assert f.check(5.0, True, IN_AIR) == FailsafeAction(Mode.RTL)
    assert texts(events) == ["Min Alt fence breached"]
    assert f.check(4.0, True, LANDING) == NONE and f.bits == 0  # landing: the floor is off, its breach gone
    assert texts(events) == ["Min Alt fence auto-disabled", "Fence breach cleared"]  # as fence_checks_async says
    assert f.check(1.0, True, LANDING) == NONE and texts(events) == []


def test_both_fences_are_named_as_ac_fence_names_them():
    assert names(1) == "Max Alt fence" and names(8) == "Min Alt fence"
    assert names(9) == "Max Alt and Min Alt fences" and names(11) == "Max Alt, Circle and Min Alt fences"


def test_targets_above_an_enabled_ceiling_are_refused_and_at_it_accepted():
    f, _e, params = fence()
    assert f.target_refusal(30.0) == ""
    params.set("FENCE_ENABLE", 1)
    params.set("FENCE_ALT_MAX", 20.0)  # read at the next command, before any tick
    assert f.target_refusal(20.0) == ""  # check_destination_within_fence refuses above it only
    assert f.target_refusal(20.5) == "altitude 20.5 m above the fence (FENCE_ALT_MAX 20 m)"
    params.set("FENCE_TYPE", 8)
    assert f.target_refusal(20.5) == ""


@pytest.mark.parametrize(
    "values, failure",
    [({"FENCE_TYPE": 0}, "Fences enabled, but none selected"),
     ({"FENCE_TYPE": 4}, "Fences enabled, but none selected"),  # a polygon needs points: none are ever loaded
     ({"FENCE_ALT_MAX": 10.0, "FENCE_ALT_MIN": 20.0}, "FENCE_ALT_MAX < FENCE_ALT_MIN"),
     ({"FENCE_ALT_MAX": 10.0, "FENCE_ALT_MIN": 0.0, "FENCE_MARGIN": 5.0}, "FENCE_MARGIN too big"),
     ({"FENCE_ALT_MAX": 10.0, "FENCE_ALT_MIN": 0.0, "FENCE_MARGIN": 4.9}, None)],
)  # fmt: skip
def test_prearm_checks_are_ac_fences(values, failure):
    f, _e, _p = fence(FENCE_ENABLE=1, **values)
    assert f.prearm_failures() == ([failure] if failure else [])


def test_disabling_the_fence_clears_its_breach():
    f, _e, params = fence(**ON)
    f.check(25.0, True, IN_AIR)
    params.set("FENCE_ENABLE", 0)
    f.configure()
    assert f.bits == 0 and not f.enabled and f.prearm_failures() == []


@pytest.mark.parametrize(
    "values, bits",
    [({}, (True, False)), (ON, (True, True)), ({**ON, "FENCE_ACTION": 0}, (True, False)),
     ({**ON, "FENCE_TYPE": 4}, (False, False)), ({**ON, "FENCE_TYPE": 8}, (True, False))],
)  # fmt: skip
def test_sys_status_present_and_enabled_as_ac_fence(values, bits):
    f, _e, _p = fence(**values)
    assert f.sys_status() == bits  # a floor alone is enabled only once reached (TYPE 8)


def item(z: float, frame: int = Frame.GLOBAL_RELATIVE_ALT_INT, cmd: int = Cmd.NAV_WAYPOINT) -> MissionItem:
    return MissionItem(3, frame, cmd, z=z)


def test_mission_items_above_the_ceiling_are_refused_with_invalid_param7():
    p = ParamSet(ON)
    assert item_check(item(20.0), p, 500.0).ok
    bad = item_check(item(20.5), p, 500.0)
    assert bad.result == Result.INVALID_PARAM7 and bad.reason == "item 3: altitude 20.5 m above FENCE_ALT_MAX 20 m"
    assert item_check(item(521.0, Frame.GLOBAL_INT), p, 500.0).result == Result.INVALID_PARAM7  # AMSL, home known
    assert item_check(item(519.0, Frame.GLOBAL_INT), p, 500.0).ok
    assert item_check(item(9999.0, Frame.GLOBAL_INT), p, math.nan).ok  # home unknown: the fence judges in flight
    assert item_check(item(50.0, cmd=Cmd.DO_JUMP), p, 500.0).ok  # its z is no altitude
    assert item_check(item(50.0), ParamSet(), 500.0).ok  # fence off


def test_rtl_returns_under_the_ceiling_by_the_margin():
    assert safe_ceiling_m(ParamSet({**ON, "FENCE_MARGIN": 3.0})) == 17.0
    assert math.isinf(safe_ceiling_m(ParamSet({**ON, "FENCE_TYPE": 8})))
