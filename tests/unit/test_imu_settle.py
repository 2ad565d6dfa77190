"""The in-air rest of ImuPrediction.fused runs at settle() (the core's finish, after the shell's reply): the same
judgement as when it ran inside fused, and before anything that resets the innovations' judgement in the same tick."""

from __future__ import annotations

import pytest

from autopilot.core.estimator import EstimatorStatus, KfConfig
from autopilot.core.events import Events
from autopilot.core.imu_estimation import ImuPrediction
from autopilot.core.imu_filter import ImuAltitudeKF
from autopilot.core.imu_health import INNOV_HOLDOFF_S, INNOV_MEAN_M

pytestmark = pytest.mark.unit

DT = 0.01


def flying_filter(alt_m: float = 5.0) -> ImuAltitudeKF:
    kf = ImuAltitudeKF(KfConfig(), 0.35, 0.02)
    kf.reset(alt_m)
    return kf


def settled_prediction() -> ImuPrediction:
    imu = ImuPrediction(Events(), 9.81)
    imu.hold_off()
    for _ in range(round(INNOV_HOLDOFF_S / DT) + 5):  # past the judgement's hold-off after a start
        imu.fused(flying_filter(), EstimatorStatus(0.0, 1.0, 0.0, True, 0), 5.0, 0.5, DT, False)
        imu.settle()
    return imu


def test_an_accelerometer_wrong_for_long_is_judged_at_settle_not_before():
    imu = settled_prediction()
    kf, wrong = flying_filter(), EstimatorStatus(2.0 * INNOV_MEAN_M / 0.03, 1.0, 0.0, True, 0)
    for _ in range(200):
        imu.fused(kf, wrong, 5.0, 0.5, DT, False)
        after_fused = imu.monitor.inconsistent
        imu.settle()
        if imu.monitor.inconsistent:
            break
    assert imu.monitor.inconsistent == "inconsistent with baro" and after_fused == ""  # judged at settle()


def test_a_hold_off_in_the_tick_comes_after_the_ticks_own_innovation():
    imu = settled_prediction()
    imu.fused(flying_filter(6.0), EstimatorStatus(0.2, 1.0, 0.0, True, 0), 6.0, 0.5, DT, False)
    imu.hold_off()  # a divergence reset later in the same tick (the estimation part's _diverged_reset)
    assert imu._ticks[-1][3] == 6.0  # the tick was kept for a rebuild first
    assert imu.monitor._holdoff_s == INNOV_HOLDOFF_S and imu.monitor._innov_m == 0.0  # then the hold-off, whole
    n = len(imu._ticks)
    imu.settle()  # nothing left to settle: the hold-off stays whole
    assert imu.monitor._holdoff_s == INNOV_HOLDOFF_S and len(imu._ticks) == n


def test_on_the_ground_nothing_waits():
    imu = settled_prediction()
    kf = flying_filter(0.0)
    kf.x1 = 0.5
    imu.fused(kf, EstimatorStatus(0.0, 1.0, 0.0, True, 0), 0.0, 0.0, DT, True)
    assert kf.x1 < 0.5 and len(imu._ticks) == 0  # the zero-velocity update at once, the kept ticks dropped
    imu.settle()
    assert len(imu._ticks) == 0
