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
    assert cl.core.estimation.kf.rejected_count >= 90  # the gate threw the glitch away


# FS_GCS_ENABLE, ArduCopter's values: 1 RTL, 5 Land, 7 Brake; the rest as ArduCopter falls back without SmartRTL
# or a mission (2, 3, 6 RTL; 4 Land).
GCS_FS = [(1, Mode.RTL), (2, Mode.RTL), (3, Mode.RTL), (4, Mode.LAND), (5, Mode.LAND), (6, Mode.RTL), (7, Mode.BRAKE)]


@pytest.mark.parametrize("action, mode", GCS_FS)
def test_gcs_loss_actions(action, mode):
    cl = hovering(5.0)
    cl.core.gcs_lost(action)
    assert cl.core.mode == mode and Failsafe.GCS in cl.core.failsafes
    assert f"GCS lost: {mode.name}" in [t for _s, t in cl.core.events]
    cl.core.gcs_regained()
    assert Failsafe.GCS not in cl.core.failsafes


def test_gcs_loss_with_fs_rtl_returns_lands_and_disarms():
    cl = hovering(5.0)
    cl.core.gcs_lost(1)
    assert cl.core.mode == Mode.RTL and cl.core.target_alt_m == pytest.approx(15.0)
    assert cl.run_until(lambda o: not o.armed, 120.0)
    assert max(cl.trace.alt) > 14.7 and cl.plant.alt_m == 0.0 and touchdown_speed(cl) <= 0.8


def test_gcs_loss_with_fs_land_lands_and_disarms():
    cl = hovering(5.0)
    cl.core.gcs_lost(5)
    assert cl.core.mode == Mode.LAND and cl.core.state == FlightState.LANDING
    assert cl.run_until(lambda o: not o.armed, 60.0)
    assert max(cl.trace.alt[-3000:]) < 5.3 and touchdown_speed(cl) <= 0.8


def test_gcs_loss_while_landing_keeps_landing():
    cl = hovering(5.0)
    cl.core.land()
    cl.core.gcs_lost(1)  # RTL would climb back to RTL_ALT: a landing continues instead
    assert cl.core.mode == Mode.LAND and cl.core.state == FlightState.LANDING
    assert "GCS lost: continuing landing" in [t for _s, t in cl.core.events]


def test_gcs_loss_unknown_action_does_nothing():
    cl = hovering(3.0)
    cl.core.gcs_lost(0)
    cl.core.gcs_lost(99)  # outside the table's range: never set, and not acted on
    assert cl.core.failsafes == Failsafe.NONE and cl.core.mode == Mode.GUIDED


@pytest.mark.parametrize("mode", [Mode.LOITER, Mode.BRAKE, Mode.RTL])
def test_altitude_holding_modes_refused_while_the_baro_is_lost(mode):
    cl = hovering()
    cl.baro.failed = True
    cl.run_for(2.0)
    assert Failsafe.BARO in cl.core.failsafes and cl.core.mode == Mode.LAND
    res = cl.core.set_mode(mode)
    assert not res.ok and res.reason == f"Mode {mode.name}: need alt estimate (baro lost)"
    assert cl.core.mode == Mode.LAND and cl.core.state == FlightState.LANDING


def test_estimator_divergence_is_reset_and_reported():
    cl = hovering(5.0)
    cl.core.estimation.kf.x0 = cl.core.estimation.kf.x1 = float(
        "nan"
    )  # a numerical fault: the state is no longer a number
    cl.tick()
    texts = [t for _s, t in cl.core.events]
    assert any("diverged" in t for t in texts)
    assert cl.core.estimate.var_alt_m2 < 10.0
    cl.run_for(5.0)
    assert abs(cl.plant.alt_m - 5.0) < 0.3 and Failsafe.EKF not in cl.core.failsafes
