"""Source switching in the fused filter, flown in process: a source lost (timeout) or failing its gate is dropped
with a STATUSTEXT and comes back; a lost barometer with GPS altitude healthy keeps flying; all lost, the existing
dead-reckoning descent. And what the telemetry says of it (ESTIMATOR_STATUS, EKF_STATUS_REPORT, DISTANCE_SENSOR)."""

import numpy as np
import pytest

from autopilot.core.flight import Failsafe, FlightState
from autopilot.core.params import ParamSet
from autopilot.shell import telemetry_fusion as tf
from autopilot.wire.dialect import MAV
from sim_bridge.batch.closed_loop import ClosedLoop
from sim_bridge.plant.gps import GpsConfig
from sim_bridge.plant.rangefinder import RangefinderConfig

pytestmark = pytest.mark.closed_loop


def fused_hover(alt_m=10.0, **params):
    p = ParamSet({"ALT_SRC_GPS": 1, "ALT_SRC_RNG": 1, "ALT_GPS_NOISE": 0.3, **params})
    loop = ClosedLoop(p, gps=GpsConfig(noise_m=0.3, tau_s=2.0), rangefinder=RangefinderConfig(), seed=3)
    loop.arm_and_takeoff(alt_m)
    assert loop.run_until(lambda o: o.state == FlightState.IN_AIR, 30.0)
    loop.run_for(5.0)
    return loop


def texts(loop):
    return [t for _s, t in loop.core.events]


def test_gps_timeout_drops_it_with_a_statustext_and_it_comes_back():
    loop = fused_hover()
    assert loop.last.fusion.gps.healthy
    loop.gps.silent = True
    assert loop.run_until(lambda o: not o.fusion.gps.healthy, 3.0)
    assert "EKF: GPS alt lost: no data for 1 s" in texts(loop)
    loop.run_for(5.0)
    assert loop.core.flying and abs(loop.plant.alt_m - 10.0) < 0.5  # on the barometer alone
    loop.gps.silent = False
    assert loop.run_until(lambda o: o.fusion.gps.healthy, 2.0)
    assert "EKF: GPS alt back" in texts(loop)


def test_gps_failing_its_gate_is_dropped_then_restored():
    loop = fused_hover()
    loop.gps.error_m += 30.0  # a wrong altitude (the error process carries it, decaying over its 2 s)
    bias = []
    for _ in range(int(2.0 / loop.dt_s)):
        loop.tick()
        if loop.k % 20 == 0:
            loop.gps.error_m += 30.0 * (1.0 - np.exp(-0.2 / 2.0))  # held at about 30 m
        bias.append(loop.last.fusion.bias_m)
    assert loop.last.fusion.gps.rejected > 5
    assert abs(bias[-1] - bias[0]) < 0.2  # the filter did not follow it
    for _ in range(int(5.0 / loop.dt_s)):
        loop.tick()
        if loop.k % 20 == 0:
            loop.gps.error_m += 30.0 * (1.0 - np.exp(-0.2 / 2.0))
    assert "EKF: GPS alt dropped: innovations fail gate" in texts(loop)
    assert not loop.last.fusion.gps.healthy
    glitch = tf.estimator_status(loop.time_s, loop.last)
    assert glitch[1] & MAV.ESTIMATOR_GPS_GLITCH
    loop.gps.error_m = 0.0
    assert loop.run_until(lambda o: o.fusion.gps.healthy, 3.0)
    assert "EKF: GPS alt restored" in texts(loop)


def test_baro_lost_with_gps_healthy_keeps_flying_then_all_lost_descends():
    loop = fused_hover(ALT_SRC_RNG=0)
    loop.baro.failed = True
    loop.run_for(20.0)
    out = loop.last
    assert not out.status.failsafes & Failsafe.BARO and loop.core.flying
    a = loop.trace.arrays()
    assert np.max(np.abs(a["alt"][-2000:] - 10.0)) < 1.0  # held on GPS altitude alone
    loop.gps.silent = True
    assert loop.run_until(lambda o: bool(o.status.failsafes & Failsafe.BARO), 3.0)
    assert "Baro lost: dead-reckoning descent" in texts(loop)
    assert loop.run_until(lambda o: not o.armed, 60.0)
    assert loop.plant.alt_m == 0.0


def test_telemetry_reports_the_sources():
    loop = fused_hover(alt_m=5.0)
    out = loop.last
    st = tf.estimator_status(loop.time_s, out)
    assert st[1] & MAV.ESTIMATOR_POS_VERT_AGL and st[1] & MAV.ESTIMATOR_POS_VERT_ABS
    assert 0.0 < st[4] < 1.0  # pos_vert_ratio: passing
    assert 0.0 < st[6] < 1.0  # hagl_ratio
    ekf = tf.ekf_status_report(out)
    assert ekf[0] & MAV.EKF_POS_VERT_AGL and 0.0 < ekf[3] < 1.0
    ds = tf.distance_sensor(loop.time_s, out)
    assert ds[1:3] == (5, 800) and abs(ds[3] - (loop.plant.alt_m + 0.1) * 100.0) < 10.0
    assert ds[6] == MAV.MAV_SENSOR_ROTATION_PITCH_270
