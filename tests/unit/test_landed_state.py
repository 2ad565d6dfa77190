"""The landed-state part alone (autopilot.core.landed): takeoff complete or timed out, auto-disarm, the land
detector's verdict, the dead-reckoned landing and LAND's flare, on made-up estimates and a tick clock."""

import math

import pytest

from autopilot.core.estimator import Estimate
from autopilot.core.events import Events
from autopilot.core.landed import (
    AUTO_DISARM,
    DEAD_RECKONED,
    FLARE_MIN_MPS,
    NOTHING,
    TIMED_OUT,
    TOUCHDOWN,
    LandedState,
)
from autopilot.core.records import FlightState

pytestmark = pytest.mark.unit

DT = 0.01
WEIGHT_N = 24.525
LAND_SPEED = 0.5


def est(alt_m: float, climb_mps: float = 0.0) -> Estimate:
    return Estimate(alt_m, climb_mps, 0.01, 0.01, True)


def part(disarm_delay_s: float = 2.0, tkoff_timeout_s: float = 3.0) -> tuple[LandedState, Events]:
    events = Events()
    landed = LandedState(events)
    landed.configure(disarm_delay_s, tkoff_timeout_s, LAND_SPEED)
    return landed, events


def tick(landed: LandedState, e: Estimate, target_alt_m: float = 10.0, thrust_n: float = WEIGHT_N,
         lost_alt_m: float = math.nan, airborne: bool = False):  # fmt: skip
    return landed.update(e, DT, target_alt_m, thrust_n, WEIGHT_N, lost_alt_m, airborne)


def texts(events: Events) -> list[str]:
    return [t for _s, t in events.drain()]


def test_takeoff_completes_within_its_margin_of_the_target():
    landed, events = part()
    landed.set_state(FlightState.TAKEOFF)
    assert tick(landed, est(9.85)) is NOTHING and landed.state == FlightState.TAKEOFF  # 0.15 m short: 1 % is 0.1 m
    assert tick(landed, est(9.91)) is NOTHING
    assert landed.state == FlightState.IN_AIR and texts(events) == ["Takeoff complete"]


def test_a_takeoff_that_stays_on_the_ground_times_out_once_its_time_is_up():
    landed, events = part(tkoff_timeout_s=1.0)
    landed.set_state(FlightState.TAKEOFF)
    results = [tick(landed, est(0.2)) for _ in range(120)]
    first = results.index(TIMED_OUT)
    assert 99 <= first <= 100 and texts(events)[0] == "Takeoff timed out: landing"
    assert all(r is NOTHING for r in results[:first])


def test_a_slow_takeoff_above_half_a_metre_does_not_time_out():
    landed, _ = part(tkoff_timeout_s=1.0)
    landed.set_state(FlightState.TAKEOFF)
    assert all(tick(landed, est(0.6)) is NOTHING for _ in range(300))


def test_auto_disarm_after_the_delay_on_the_ground_and_never_with_delay_zero():
    landed, _ = part(disarm_delay_s=0.5)
    results = [tick(landed, est(0.0)) for _ in range(60)]
    assert results.index(AUTO_DISARM) in (49, 50)
    landed.armed()  # arming again restarts the count
    assert tick(landed, est(0.0)) is NOTHING
    never, _ = part(disarm_delay_s=0.0)
    assert all(tick(never, est(0.0)) is NOTHING for _ in range(500))


def test_a_descent_then_ground_contact_is_a_touchdown_and_the_spool_runs_up_first():
    landed, events = part()
    landed.set_state(FlightState.LANDING)
    for _ in range(50):  # established descent at LAND_SPEED
        assert tick(landed, est(2.0, -LAND_SPEED)) is NOTHING
    spools, result = [], NOTHING
    for _ in range(100):  # the descent stops: contact, maybe landed, landed
        result = tick(landed, est(0.0, -0.1), thrust_n=0.5 * WEIGHT_N)
        spools.append(landed.spool())
        if result is not NOTHING:
            break
    assert result is TOUCHDOWN and texts(events) == ["Landed"]
    assert spools[0] == 0.0 and spools[-1] == 1.0 and spools == sorted(spools)
    landed.set_state(FlightState.ON_GROUND)
    assert landed.spool() == 0.0  # a state change resets the detector


def test_the_rangefinder_seeing_air_keeps_a_slow_flare_from_landing():
    landed, _ = part()
    landed.set_state(FlightState.LANDING)
    results = [tick(landed, est(0.3, -0.05), thrust_n=0.9 * WEIGHT_N, airborne=True) for _ in range(400)]
    assert all(r is NOTHING for r in results)
    results = [tick(landed, est(0.3, -0.05), thrust_n=0.9 * WEIGHT_N) for _ in range(400)]
    assert TOUCHDOWN in results  # the same estimate without the rangefinder's word: settled, landed


def test_a_dead_reckoned_estimate_well_below_the_ground_cuts_the_motors():
    landed, events = part()
    landed.set_state(FlightState.LANDING)
    assert tick(landed, est(-2.4, -0.5), lost_alt_m=10.0) is NOTHING  # margin 1.5 + 0.1·10 = 2.5 m
    assert tick(landed, est(-2.6, -0.5), lost_alt_m=10.0) is DEAD_RECKONED
    assert texts(events) == ["Baro lost: landed by dead reckoning"]
    assert tick(landed, est(-2.6, -0.5)) is NOTHING  # the barometer back: no dead reckoning


def test_land_flares_near_the_ground_only_with_the_rangefinder():
    landed, _ = part()
    assert landed.landing_sink_mps(0.75, rng_near=False) == LAND_SPEED
    assert landed.landing_sink_mps(5.0, rng_near=True) == LAND_SPEED
    assert landed.landing_sink_mps(0.75, rng_near=True) == pytest.approx(LAND_SPEED / 2)
    assert landed.landing_sink_mps(0.0, rng_near=True) == FLARE_MIN_MPS
