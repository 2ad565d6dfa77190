"""ArduCopter's modes on the in-process closed loop (sim clock only): LOITER and BRAKE stop a climb and hold, RTL
climbs to RTL_ALT, loiters RTL_LOIT_TIME over home, lands and disarms, AUTO is refused, and the modes ArduCopter
will not arm in refuse arming."""

import numpy as np
import pytest

from autopilot.core.flight import FlightState, Mode
from autopilot.core.modes import BRAKE_LIMITS
from autopilot.core.params import ParamSet
from autopilot.core.reference import stopping_point
from sim_bridge.batch.closed_loop import ClosedLoop

pytestmark = pytest.mark.closed_loop

HOLD_TOL_M = 0.5


def hovering(alt_m, params=None, seed=5):
    cl = ClosedLoop(params, seed=seed)
    cl.arm_and_takeoff(alt_m)
    assert cl.run_until(lambda o: o.state == FlightState.IN_AIR, 30.0)
    cl.run_for(3.0)
    return cl


def since(cl, k0, key):
    return cl.trace.arrays()[key][k0:]


def touchdown_speed(cl):
    a = cl.trace.arrays()
    on = np.nonzero((a["alt"][1:] == 0.0) & (a["alt"][:-1] > 0.0))[0]
    assert len(on), "never touched down"
    return -float(a["climb"][on[-1]])


def climbing(seed=5):
    """Taking off to 30 m, caught at full climb rate passing 8 m."""
    cl = ClosedLoop(seed=seed)
    cl.arm_and_takeoff(30.0)
    assert cl.run_until(lambda o: cl.plant.alt_m > 8.0, 20.0)
    assert cl.plant.climb_mps > 2.0
    return cl


@pytest.mark.parametrize("mode", [Mode.LOITER, Mode.BRAKE])
def test_loiter_and_brake_stop_an_interrupted_climb_and_hold_where_they_stop(mode):
    cl = climbing()
    k0, alt0, climb0 = len(cl.trace.t), cl.plant.alt_m, cl.plant.climb_mps
    assert cl.core.set_mode(mode).ok
    assert cl.core.mode == mode and cl.core.state == FlightState.IN_AIR
    hold = cl.core.target_alt_m
    limits = BRAKE_LIMITS if mode == Mode.BRAKE else cl.core.ref_limits
    # The hold is where the path can stop from the estimated state under the mode's limits.
    est = cl.last.estimate
    assert hold == pytest.approx(stopping_point(est.alt_m, est.climb_mps, limits), abs=0.05)
    assert 0.0 < hold - alt0 < climb0**2 / (2 * limits.accel_max_mps2) + 0.5
    cl.run_for(20.0)
    alt = since(cl, k0, "alt")
    assert alt.max() <= hold + HOLD_TOL_M  # never past the hold by more than the tolerance
    settled = alt[500:]  # from 5 s after the command on: held within the tolerance for 15 s
    assert np.abs(settled - hold).max() < HOLD_TOL_M
    assert not since(cl, k0, "saturated").any()  # the stop stays inside the thrust limits
    assert cl.core.mode == mode and cl.core.target_alt_m == hold


def test_brake_stops_shorter_than_loiter():
    overshoot = {}
    for mode in (Mode.LOITER, Mode.BRAKE):
        cl = climbing()
        k0, alt0 = len(cl.trace.t), cl.plant.alt_m
        cl.core.set_mode(mode)
        cl.run_for(5.0)
        overshoot[mode] = since(cl, k0, "alt").max() - alt0
    assert overshoot[Mode.BRAKE] < 0.6 * overshoot[Mode.LOITER]


def test_rtl_from_5m_climbs_to_rtl_alt_loiters_over_home_then_lands_and_disarms():
    cl = hovering(5.0)
    p = cl.core.params
    assert (p["RTL_ALT"], p["RTL_LOIT_TIME"], p["LAND_SPEED"]) == (1500, 5000, 50)  # ArduCopter's defaults
    k0 = len(cl.trace.t)
    assert cl.core.set_mode(Mode.RTL).ok
    assert cl.core.target_alt_m == pytest.approx(15.0)
    assert cl.run_until(lambda o: not o.armed, 120.0), "RTL did not land and disarm"
    a = {k: v[k0:] for k, v in cl.trace.arrays().items()}
    landing = np.nonzero(a["state"] == int(FlightState.LANDING))[0]
    # Arrived: the reference and the estimate within 20 cm of the return altitude (ArduCopter's rule).
    arrived = np.nonzero((np.abs(a["ref_alt"] - 15.0) < 0.2) & (np.abs(a["est_alt"] - 15.0) < 0.2))[0]
    assert len(landing) and len(arrived)
    t_arrived, t_descent = a["t"][arrived[0]], a["t"][landing[0]]
    assert 5.0 <= t_descent - t_arrived <= 5.1  # RTL_LOIT_TIME over home
    climb_end = np.nonzero(a["t"] >= t_arrived)[0][0]
    loiter = a["alt"][climb_end : landing[0]]
    assert np.abs(loiter - 15.0).max() < 0.3 and a["alt"][:climb_end].max() < 15.3
    assert touchdown_speed(cl) <= 0.5 + 0.3  # LAND_SPEED 50 cm/s
    assert cl.plant.alt_m == 0.0 and cl.core.state == FlightState.ON_GROUND
    assert cl.core.mode == Mode.GUIDED  # back to the armable boot mode, like LAND
    texts = [t for _s, t in cl.core.drain_events()]
    for text in ("Mode RTL", "RTL: returning at 15.0 m", "RTL: landing", "Landed"):
        assert text in texts


@pytest.mark.parametrize(
    "hover_m, rtl_alt_cm, return_m",
    [(8.0, 0, 8.0), (20.0, 1500, 20.0)],  # RTL_ALT 0, or below the vehicle: return at the current altitude
)
def test_rtl_at_or_above_rtl_alt_returns_at_the_current_altitude(hover_m, rtl_alt_cm, return_m):
    cl = hovering(hover_m, ParamSet({"RTL_ALT": rtl_alt_cm, "RTL_LOIT_TIME": 2000}))
    k0 = len(cl.trace.t)
    assert cl.core.set_mode(Mode.RTL).ok
    assert cl.core.target_alt_m == pytest.approx(return_m, abs=0.1)
    cl.run_for(1.5)
    assert cl.core.state == FlightState.IN_AIR  # loitering RTL_LOIT_TIME (2 s), not yet descending
    assert cl.run_until(lambda o: not o.armed, 120.0)
    assert since(cl, k0, "alt").max() < return_m + 0.3
    assert cl.core.mode == Mode.GUIDED


def test_rtl_interrupted_by_guided_stops_and_land_then_rtl_climbs_again():
    cl = hovering(5.0)
    cl.core.set_mode(Mode.RTL)
    assert cl.run_until(lambda o: cl.plant.alt_m > 8.0, 10.0)
    assert cl.core.set_mode(Mode.GUIDED).ok and cl.core.target_alt_m < 10.0  # stopped on the way up
    cl.run_for(5.0)
    assert abs(cl.plant.alt_m - cl.core.target_alt_m) < 0.3
    assert cl.core.set_mode(Mode.LAND).ok
    cl.run_for(3.0)
    assert cl.core.set_mode(Mode.RTL).ok and cl.core.state == FlightState.IN_AIR
    assert cl.core.target_alt_m == pytest.approx(15.0)
    assert cl.run_until(lambda o: cl.plant.alt_m > 14.7, 20.0)


def test_auto_is_refused_with_a_reason_on_the_ground_and_in_the_air():
    cl = ClosedLoop()
    cl.run_until(lambda o: not cl.core.prearm_failures(), 5.0)
    res = cl.core.set_mode(Mode.AUTO)
    assert not res.ok and res.reason == "AUTO: no mission" and cl.core.mode == Mode.GUIDED
    cl = hovering(3.0)
    res = cl.core.set_mode(Mode.AUTO)
    assert not res.ok and res.reason == "AUTO: no mission" and cl.core.mode == Mode.GUIDED


@pytest.mark.parametrize("mode", [Mode.LAND, Mode.RTL, Mode.BRAKE])
def test_arming_refused_in_land_rtl_and_brake_which_may_be_selected_on_the_ground(mode):
    cl = ClosedLoop()
    cl.run_until(lambda o: not cl.core.prearm_failures(), 5.0)
    assert cl.core.set_mode(mode).ok  # disarmed on the ground: any mode but AUTO may be selected
    res = cl.core.arm()
    assert not res.ok and res.reason == f"PreArm: mode {mode.name} is not armable"
    assert not cl.core.armed
    assert cl.core.set_mode(Mode.GUIDED).ok and cl.core.arm().ok


@pytest.mark.parametrize("mode", [Mode.LOITER, Mode.ALT_HOLD])
def test_arming_allowed_in_loiter_and_alt_hold_but_takeoff_needs_guided(mode):
    cl = ClosedLoop()
    cl.run_until(lambda o: not cl.core.prearm_failures(), 5.0)
    assert cl.core.set_mode(mode).ok and cl.core.arm().ok
    assert cl.core.takeoff(5.0).reason == f"Takeoff: needs GUIDED, mode is {mode.name}"


def test_rtl_selected_armed_on_the_ground_stays_down_and_auto_disarms_to_guided():
    cl = ClosedLoop(ParamSet({"DISARM_DELAY": 2.0}))
    cl.run_until(lambda o: not cl.core.prearm_failures(), 5.0)
    assert cl.core.arm().ok and cl.core.set_mode(Mode.RTL).ok
    out = cl.tick()
    assert out.state == FlightState.ON_GROUND and out.u == pytest.approx(0.1 * cl.core.model.u_max)  # MOT_SPIN_ARM
    assert cl.run_until(lambda o: not o.armed, 5.0)
    assert cl.plant.alt_m == 0.0 and cl.core.mode == Mode.GUIDED
