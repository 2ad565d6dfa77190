"""The throttle stick on the in-process closed loop (sim clock only): in ALT_HOLD and LOITER the stick is the climb
rate (ArduCopter's mode_althold.cpp), centre holds, GUIDED ignores it, a high stick refuses arming, and a lost
stream gives FS_THR_ENABLE's mode."""

import numpy as np
import pytest

from autopilot.core.flight import FlightState, Mode
from autopilot.core.params import ParamSet
from autopilot.core.pos_control import MIN_HOLD_ALT_M
from sim_bridge.batch.closed_loop import ClosedLoop

pytestmark = pytest.mark.closed_loop

CENTRE, FULL_UP, FULL_DOWN = 500.0, 1000.0, 0.0


def hovering_in(mode, alt_m=10.0, params=None, seed=5):
    cl = ClosedLoop(params, seed=seed)
    cl.arm_and_takeoff(alt_m)
    assert cl.run_until(lambda o: o.state == FlightState.IN_AIR, 30.0)
    cl.run_for(3.0)
    assert cl.core.set_mode(int(mode)).ok
    return cl


def stick(cl, value):
    cl.core.pilot_input(value, cl.core.time_s)


def truth_over(cl, duration_s):
    """Run ``duration_s`` and return the true (time, altitude, climb) over it."""
    k0 = len(cl.trace.t)
    cl.run_for(duration_s)
    a = cl.trace.arrays()
    return a["t"][k0:], a["alt"][k0:], a["climb"][k0:]


def steady_climb(t, alt):
    """The climb rate of the last half of a run (m/s), fitted."""
    half = len(t) // 2
    return float(np.polyfit(t[half:], alt[half:], 1)[0])


@pytest.mark.parametrize("mode", [Mode.ALT_HOLD, Mode.LOITER])
def test_the_stick_is_the_climb_rate(mode):
    p = ParamSet({"PILOT_SPEED_UP": 200, "PILOT_SPEED_DN": 120})
    cl = hovering_in(mode, params=p)
    stick(cl, CENTRE)
    _, alt, _ = truth_over(cl, 6.0)
    assert np.ptp(alt) < 0.5
    stick(cl, FULL_UP)
    t, alt, _ = truth_over(cl, 5.0)
    assert steady_climb(t, alt) == pytest.approx(2.0, rel=0.1)
    stick(cl, CENTRE)
    t, alt, climb = truth_over(cl, 4.0)
    stopped = t[np.abs(climb) < 0.1]
    assert stopped.size and stopped[0] - t[0] < 1.0 + 0.3  # PILOT_ACCEL_Z 2.5 m/s² stops 2 m/s in 0.8 s
    assert np.ptp(alt[t > t[0] + 2.0]) < 0.2  # then holds
    stick(cl, FULL_DOWN)
    t, alt, _ = truth_over(cl, 5.0)
    assert steady_climb(t, alt) == pytest.approx(-1.2, rel=0.1)


def test_the_descent_stops_above_the_ground_and_the_climb_below_alt_max():
    cl = hovering_in(Mode.ALT_HOLD, alt_m=3.0, params=ParamSet({"ALT_MAX": 6.0}))
    stick(cl, FULL_DOWN)
    _, alt, _ = truth_over(cl, 8.0)
    assert alt.min() > 0.2 and alt[-1] == pytest.approx(MIN_HOLD_ALT_M, abs=0.3)
    assert cl.core.state == FlightState.IN_AIR and cl.core.armed
    stick(cl, FULL_UP)
    _, alt, _ = truth_over(cl, 10.0)
    assert alt.max() < 6.3 and alt[-1] > 5.0


def test_guided_ignores_the_stick_and_the_hold_follows_when_alt_hold_is_left():
    cl = hovering_in(Mode.GUIDED)
    stick(cl, FULL_UP)
    _, alt, _ = truth_over(cl, 4.0)
    assert np.ptp(alt) < 0.3
    assert cl.core.set_mode(int(Mode.ALT_HOLD)).ok
    truth_over(cl, 3.0)  # climbing
    assert cl.core.set_mode(int(Mode.GUIDED)).ok
    truth_over(cl, 3.0)
    _, alt, climb = truth_over(cl, 3.0)  # GUIDED holds where the climb stopped: the stick is ignored again
    assert np.ptp(alt) < 0.2 and np.abs(climb).max() < 0.2
    assert alt.mean() == pytest.approx(cl.core.target_alt_m, abs=0.2) and alt.mean() > 15.0


def test_a_high_stick_refuses_arming_in_alt_hold_only():
    cl = ClosedLoop(seed=5)
    cl.run_for(3.0)
    assert cl.core.set_mode(int(Mode.ALT_HOLD)).ok
    stick(cl, 900.0)
    res = cl.core.arm()
    assert not res.ok and res.reason == "Arm: Throttle too high"
    assert cl.core.arm(force=True).ok and cl.core.disarm().ok  # force skips ArduCopter's arm checks
    stick(cl, CENTRE)
    assert cl.core.arm().ok and cl.core.disarm().ok
    stick(cl, 900.0)
    assert cl.core.set_mode(int(Mode.GUIDED)).ok and cl.core.arm().ok  # GUIDED needs no stick


@pytest.mark.parametrize("action, mode", [(1, Mode.RTL), (3, Mode.LAND), (7, Mode.BRAKE)])
def test_the_stick_lost_in_loiter_gives_fs_thr_enables_mode(action, mode):
    cl = hovering_in(Mode.LOITER)
    stick(cl, FULL_UP)
    truth_over(cl, 2.0)
    cl.core.pilot_input(None, cl.core.time_s, lost_action=action)  # as the shell reports a lost stream
    assert cl.core.mode == mode
    assert cl.core.failsafes != 0
    stick(cl, CENTRE)
    assert cl.core.failsafes == 0 and cl.core.mode == mode  # cleared; the mode stays, as ArduCopter's


def test_the_stick_lost_in_guided_keeps_flying():
    cl = hovering_in(Mode.GUIDED)
    stick(cl, CENTRE)
    cl.core.pilot_input(None, cl.core.time_s, lost_action=1)
    assert cl.core.mode == Mode.GUIDED and cl.core.failsafes != 0
    _, alt, _ = truth_over(cl, 3.0)
    assert np.ptp(alt) < 0.3
