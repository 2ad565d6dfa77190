"""Issue 6 on the in-process closed loop: barometer loss and glitch (sim clock only)."""

import numpy as np
import pytest

from autopilot.core.flight import Failsafe, FlightState, Mode
from sim_bridge.batch.closed_loop import ClosedLoop

pytestmark = pytest.mark.closed_loop


def hovering(alt=10.0, seed=3):
    cl = ClosedLoop(seed=seed)
    cl.arm_and_takeoff(alt)
    assert cl.run_until(lambda o: o.state == FlightState.IN_AIR, 20.0)
    cl.run_for(3.0)
    return cl


def touchdown_speed(cl):
    a = cl.trace.arrays()
    on = np.nonzero((a["alt"][1:] == 0.0) & (a["alt"][:-1] > 0.0))[0]
    assert len(on), "never touched down"
    return -float(a["climb"][on[0]])


def test_baro_stops_in_flight_descends_and_lands_softly():
    cl = hovering()
    events_before = len(cl.core.events)
    cl.baro.failed = True
    assert cl.run_until(lambda o: not o.armed, 90.0), "still armed 90 s after the baro died"
    texts = [t for _s, t in cl.core.events[events_before:]]
    assert any("Baro lost" in t for t in texts)
    assert cl.plant.alt_m == 0.0
    assert touchdown_speed(cl) <= 1.0
    assert Failsafe.BARO in cl.core.failsafes


def test_baro_returns_during_descent_recovers_and_lands_normally():
    cl = hovering()
    cl.baro.failed = True
    cl.run_for(4.0)
    assert Failsafe.BARO in cl.core.failsafes and cl.core.mode == Mode.LAND
    cl.baro.failed = False
    cl.run_for(0.1)
    assert Failsafe.BARO not in cl.core.failsafes
    assert abs(cl.core.estimate.alt_m - cl.plant.alt_m) < 0.5
    assert cl.run_until(lambda o: not o.armed, 60.0)
    assert touchdown_speed(cl) <= 1.0


def test_20m_baro_glitch_for_1s_barely_moves_the_vehicle():
    cl = hovering()
    a0 = len(cl.trace.t)
    cl.baro.glitch_m = 20.0
    cl.run_for(1.0)
    cl.baro.glitch_m = 0.0
    cl.run_for(5.0)
    alt = np.asarray(cl.trace.alt[a0:])
    assert np.max(np.abs(alt - 10.0)) < 0.5
    assert cl.core.kf.rejected_count >= 90  # the gate threw the glitch away


def test_gcs_loss_actions():
    for action, mode in ((1, Mode.LAND), (2, Mode.ALT_HOLD)):
        cl = hovering(5.0)
        cl.core.gcs_lost(action)
        assert cl.core.mode == mode and Failsafe.GCS in cl.core.failsafes
        cl.core.gcs_regained()
        assert Failsafe.GCS not in cl.core.failsafes


def test_estimator_divergence_is_reset_and_reported():
    cl = hovering(5.0)
    cl.core.kf.x0 = cl.core.kf.x1 = float("nan")  # a numerical fault: the state is no longer a number
    cl.tick()
    texts = [t for _s, t in cl.core.events]
    assert any("diverged" in t for t in texts)
    assert cl.core.estimate.var_alt_m2 < 10.0
    cl.run_for(5.0)
    assert abs(cl.plant.alt_m - 5.0) < 0.3 and Failsafe.EKF not in cl.core.failsafes
