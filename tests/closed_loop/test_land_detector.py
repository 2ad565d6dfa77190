"""The land detector on the in-process closed loop (sim clock): prompt after touchdown, never fooled in the air.

ArduCopter's land detector wants about a second of "landed" conditions (``LAND_DETECTOR_TRIGGER_SEC``); ours
must report ON_GROUND within 1.2 s of the truth's touchdown, and a hover or a descent must never look landed.
"""

from __future__ import annotations

import pytest

from autopilot.core.flight import FlightState, Mode
from autopilot.core.params import SPECS, ParamSet
from sim_bridge.batch.closed_loop import ClosedLoop

pytestmark = pytest.mark.closed_loop

REPORT_WITHIN_S = 1.2


def land_speed(mps: float) -> float:
    """LAND_SPEED's value for ``mps`` in the table's own unit (m/s here, cm/s under ArduCopter's meaning)."""
    return mps * 100.0 if SPECS["LAND_SPEED"].unit == "cm/s" else mps


def hovering(alt_m: float, seed: int, params: dict | None = None) -> ClosedLoop:
    loop = ClosedLoop(ParamSet(params or {}), seed=seed)
    loop.arm_and_takeoff(alt_m)
    assert loop.run_until(lambda o: o.state == FlightState.IN_AIR, 30.0)
    loop.run_for(3.0)
    return loop


def land(loop: ClosedLoop, timeout_s: float = 60.0) -> tuple[float, float]:
    """LAND from where the loop is: (the truth's touchdown time, the time of the first ON_GROUND output). Fails
    on an ON_GROUND with the vehicle still in the air."""
    assert loop.core.set_mode(Mode.LAND).ok and loop.core.state == FlightState.LANDING
    touchdown = None
    end = loop.time_s + timeout_s
    while loop.time_s < end:
        out = loop.tick()  # sensed at t, then the plant stepped to t + dt
        if out.state == FlightState.ON_GROUND:
            assert touchdown is not None, f"ON_GROUND at {out.time_s:.2f} s, {loop.plant.alt_m:.2f} m up"
            return touchdown, out.time_s
        if touchdown is None and loop.plant.alt_m <= 0.0:
            touchdown = loop.time_s
    raise AssertionError(f"not landed within {timeout_s:g} s of LAND")


@pytest.mark.parametrize("seed", range(1, 9))
@pytest.mark.parametrize("alt_m", [1.0, 5.0])
def test_on_ground_within_1_2_s_of_touchdown(alt_m, seed):
    loop = hovering(alt_m, seed)
    touchdown, on_ground = land(loop)
    delay = on_ground - touchdown
    assert 0.0 < delay <= REPORT_WITHIN_S, f"ON_GROUND {delay:.2f} s after the truth's touchdown"
    assert not loop.core.armed and loop.core.mode == Mode.GUIDED  # disarmed, LAND left as ArduCopter does


@pytest.mark.parametrize("land_speed_mps", [0.3, 0.6, 0.95])  # LAND_SPEED's range, 30…95 cm/s
def test_prompt_at_other_landing_speeds(land_speed_mps):
    loop = hovering(5.0, seed=5)
    assert loop.core.params.set("LAND_SPEED", land_speed(land_speed_mps))[0]
    touchdown, on_ground = land(loop)
    assert on_ground - touchdown <= REPORT_WITHIN_S


@pytest.mark.parametrize("alt_m", [1.0, 5.0])
def test_a_30_s_hover_is_never_landed(alt_m):
    loop = hovering(alt_m, seed=11)
    start = len(loop.trace.t)
    loop.run_for(30.0)
    states = set(loop.trace.state[start:])
    assert states == {int(FlightState.IN_AIR)} and loop.core.armed
    assert abs(loop.plant.alt_m - alt_m) < 0.3


@pytest.mark.parametrize("gust_n", [2.0, 5.0])
def test_an_updraft_in_the_descent_is_not_a_landing(gust_n):
    """A vertical gust (positive up) for 2 s in the middle of a LAND descent from 10 m: the controller cuts the
    thrust and the descent slows, but the vehicle is in the air; it must land only on the ground."""
    t_gust = {}

    def gust(t_s: float) -> float:
        at = t_gust.get("at")
        return gust_n if at is not None and at <= t_s < at + 2.0 else 0.0

    loop = ClosedLoop(seed=4, disturbance=gust)
    loop.arm_and_takeoff(10.0)
    assert loop.run_until(lambda o: o.state == FlightState.IN_AIR, 30.0)
    loop.run_for(3.0)
    t_gust["at"] = loop.time_s + 6.0  # at about 7 m
    touchdown, on_ground = land(loop)
    assert on_ground - touchdown <= REPORT_WITHIN_S
