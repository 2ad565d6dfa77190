"""Issue 21, must-show 5, on the in-process closed loop: a GUIDED climb past FENCE_ALT_MAX triggers FENCE_ACTION,
the fence's floor, and targets outside the fence refused (sim clock only)."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.core.flight import Failsafe, FlightState, Mode
from autopilot.core.params import ParamSet
from sim_bridge.batch.closed_loop import ClosedLoop

pytestmark = pytest.mark.closed_loop

CEILING_M = 15.0


def hovering(alt_m: float = 10.0, **params: float) -> ClosedLoop:
    cl = ClosedLoop(ParamSet(params), seed=5)
    cl.arm_and_takeoff(alt_m)
    assert cl.run_until(lambda o: o.state == FlightState.IN_AIR, 20.0)
    cl.run_for(2.0)
    cl.core.drain_events()
    return cl


def climb_through_the_ceiling(cl: ClosedLoop, action: int) -> tuple[float, float]:
    """Climb towards 30 m with no fence; at 12 m the ceiling goes on at 15 m (a ground station setting FENCE_*).
    Returns (truth reaching the ceiling, the breach's mode change), s of sim time."""
    assert cl.core.set_target_alt(30.0).ok
    assert cl.run_until(lambda o: cl.plant.alt_m >= 12.0, 10.0)
    for name, value in (("FENCE_ALT_MAX", CEILING_M), ("FENCE_ACTION", action), ("FENCE_ENABLE", 1)):
        assert cl.core.params.set(name, value)[0]
    since_s = cl.time_s
    assert cl.run_until(lambda o: o.mode != Mode.GUIDED, 20.0), "no breach"
    changed_s = cl.time_s - cl.dt_s  # the tick that changed it
    cl.run_for(1.0)
    a = cl.trace.arrays()
    crossed_s = float(a["t"][(a["t"] >= since_s) & (a["alt"] >= CEILING_M)][0])
    return crossed_s, changed_s


def test_a_guided_climb_past_fence_alt_max_switches_to_rtl_which_returns_under_the_fence_and_lands():
    cl = hovering()
    crossed_s, changed_s = climb_through_the_ceiling(cl, 1)
    assert cl.core.mode == Mode.RTL and Failsafe.FENCE in cl.core.failsafes
    texts = [t for _s, t in cl.core.drain_events()]
    assert texts[:2] == ["Max Alt fence breached", "Mode RTL"]
    lag_s = changed_s - crossed_s
    # The estimate reaches the fence within a few ticks of the truth: after it by the filter's lag, or before it
    # by the barometer's noise (about 0.2 m: 0.1 s at the climb rate).
    assert abs(lag_s) <= 0.2, lag_s
    assert cl.run_until(lambda o: not o.armed, 90.0), "RTL did not land"
    a = cl.trace.arrays()
    after = a["t"] >= changed_s
    peak_m = float(np.max(a["alt"][after]))
    assert CEILING_M < peak_m < CEILING_M + 2.0, peak_m  # braking from the climb rate at ALT_ACC_MAX
    # RTL returned at FENCE_ALT_MAX - FENCE_MARGIN (13 m), not RTL_ALT's 15 m: it came back under the fence.
    landed_events = [t for _s, t in cl.core.drain_events()]
    assert "Fence breach cleared" in landed_events and "RTL: returning at 13.0 m" in texts
    assert Failsafe.FENCE not in cl.core.failsafes and cl.plant.alt_m == 0.0
    print(f"\nbreach to action: truth at the fence at {crossed_s:.2f} s, RTL at {changed_s:.2f} s "
          f"({lag_s * 1000:.0f} ms); peak {peak_m:.2f} m for a {CEILING_M:g} m fence")  # fmt: skip


@pytest.mark.parametrize("action, mode", [(2, Mode.LAND), (4, Mode.BRAKE), (0, Mode.GUIDED)])
def test_fence_action_land_brake_and_report_only(action, mode):
    cl = hovering()
    if action == 0:  # report only: the climb goes on to its target, the breach reported
        assert cl.core.set_target_alt(30.0).ok
        assert cl.run_until(lambda o: cl.plant.alt_m >= 12.0, 10.0)
        for name, value in (("FENCE_ALT_MAX", CEILING_M), ("FENCE_ACTION", 0), ("FENCE_ENABLE", 1)):
            cl.core.params.set(name, value)
        assert cl.run_until(lambda o: Failsafe.FENCE in o.status.failsafes, 10.0)
        cl.run_for(10.0)
        assert cl.core.mode == Mode.GUIDED and cl.plant.alt_m > 25.0
    else:
        climb_through_the_ceiling(cl, action)
    assert cl.core.mode == mode
    assert "Max Alt fence breached" in [t for _s, t in cl.core.drain_events()]


def test_with_fence_enable_0_a_climb_past_fence_alt_max_is_not_a_breach():
    cl = hovering(FENCE_ALT_MAX=12.0)
    assert cl.core.set_target_alt(20.0).ok
    assert cl.run_until(lambda o: cl.plant.alt_m >= 19.5, 20.0)
    assert cl.core.mode == Mode.GUIDED and cl.core.failsafes == Failsafe.NONE


def test_guided_targets_and_takeoffs_above_the_fence_are_refused_at_command_time():
    cl = ClosedLoop(ParamSet({"FENCE_ENABLE": 1, "FENCE_ALT_MAX": 20.0}), seed=5)
    assert cl.run_until(lambda o: not cl.core.prearm_failures(), 5.0)
    assert cl.core.arm().ok
    refused = cl.core.takeoff(25.0)
    assert not refused.ok and refused.reason == "Takeoff: altitude 25.0 m above the fence (FENCE_ALT_MAX 20 m)"
    assert cl.core.takeoff(20.0).ok  # at the ceiling is a target ArduCopter accepts
    assert cl.run_until(lambda o: o.state == FlightState.IN_AIR, 20.0)
    assert cl.core.set_target_alt(20.1).reason == "altitude 20.1 m above the fence (FENCE_ALT_MAX 20 m)"
    assert cl.core.set_target_alt(12.0).ok


def test_the_floor_raised_above_the_vehicle_is_a_breach_and_rtl_climbs_out_of_it():
    cl = hovering(FENCE_ENABLE=1, FENCE_TYPE=9, FENCE_ALT_MIN=4.0, RTL_ALT=1800, RTL_LOIT_TIME=1000)
    assert cl.core.set_target_alt(3.0).reason == "altitude 3.0 m below the fence (FENCE_ALT_MIN 4 m)"
    cl.core.params.set("FENCE_ALT_MIN", 12.0)  # a floor raised above the vehicle at 10 m
    assert cl.run_until(lambda o: o.mode != Mode.GUIDED, 1.0)
    assert cl.core.mode == Mode.RTL and "Min Alt fence breached" in [t for _s, t in cl.core.drain_events()]
    assert cl.run_until(lambda o: Failsafe.FENCE not in o.status.failsafes, 10.0)  # RTL climbs above 12 m
    assert cl.run_until(lambda o: not o.armed, 90.0), "RTL did not land"
    texts = [t for _s, t in cl.core.drain_events()]
    assert "Fence breach cleared" in texts and "Min Alt fence auto-disabled" in texts  # landing: the floor off
    assert texts.count("Min Alt fence breached") == 0
