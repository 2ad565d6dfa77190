"""The flight core's modes and states on the in-process closed loop (sim clock only)."""

import math

import pytest

from autopilot.core.flight import FlightState, Mode
from autopilot.core.params import ParamSet
from sim_bridge.batch.closed_loop import ClosedLoop

pytestmark = pytest.mark.closed_loop


def test_arming_refused_until_prearm_checks_pass_then_flies_and_lands():
    cl = ClosedLoop(seed=2)
    cl.tick()
    res = cl.core.arm()
    assert not res.ok and "PreArm" in res.reason
    assert not cl.core.takeoff(10.0).ok  # not armed
    cl.arm_and_takeoff(10.0)
    assert cl.run_until(lambda o: o.state == FlightState.IN_AIR, 15.0)
    cl.run_for(5.0)
    tail = cl.trace.arrays()["alt"][-500:]
    assert abs(tail - 10.0).max() < 0.3
    assert cl.core.land().ok and cl.core.mode == Mode.LAND
    assert cl.run_until(lambda o: not o.armed, 60.0)
    assert cl.core.state == FlightState.ON_GROUND and cl.plant.alt_m == 0.0


def test_auto_disarm_when_armed_without_takeoff():
    cl = ClosedLoop(ParamSet({"DISARM_DELAY": 3.0}))
    cl.run_until(lambda o: not cl.core.prearm_failures(), 5.0)
    assert cl.core.arm().ok
    t0 = cl.time_s
    assert cl.run_until(lambda o: not o.armed, 10.0)
    assert cl.time_s - t0 == pytest.approx(3.0, abs=0.05)


@pytest.mark.parametrize("alt", [math.nan, math.inf, -5.0, 1e6])
def test_bad_takeoff_altitudes(alt):
    cl = ClosedLoop()
    cl.run_until(lambda o: not cl.core.prearm_failures(), 5.0)
    assert cl.core.arm().ok
    res = cl.core.takeoff(alt)
    if isinstance(alt, float) and math.isnan(alt):
        assert res.ok and cl.core.target_alt_m == ParamSet()["TKOFF_ALT"]  # NaN means "use TKOFF_ALT"
    else:
        assert not res.ok and "altitude" in res.reason


def test_altitude_change_and_live_gain_change_in_guided():
    cl = ClosedLoop(seed=4)
    cl.arm_and_takeoff(5.0)
    cl.run_until(lambda o: o.state == FlightState.IN_AIR, 15.0)
    assert cl.core.set_target_alt(8.0).ok
    cl.run_for(8.0)
    assert abs(cl.plant.alt_m - 8.0) < 0.2
    assert cl.core.params.set("ALT_KP", 0.8)[0]
    cl.tick()
    assert cl.core.pos_control.controller.gains.kp == pytest.approx(0.8)
    assert not cl.core.disarm().ok  # in the air, not forced
    assert cl.core.disarm(force=True).ok
