"""ImuAltitudeKF.predict_fuse_baro (the tick's prediction and barometer fusion in one frame) is predict then fuse_baro,
bit for bit (predict is predict_fuse_baro without a sample: this holds its fusion to fuse_baro's; filterpy and the
seeded flights' hash hold the prediction): the state, covariance, counters and status, through rejections, resets
(unaided and aided), an interval change and fusions of other measurements in between (a delayed height reads the
history). And settle() (the core's after its command: the covariance's update completed and the next prediction made
early) changes no bit: one filter settles every tick, the other never does."""

import math
import struct

import numpy as np
import pytest

from autopilot.core.estimator import KfConfig
from autopilot.core.fusion import HeightGate
from autopilot.core.imu_filter import ImuAltitudeKF

pytestmark = pytest.mark.unit


def _state(kf: ImuAltitudeKF) -> bytes:
    """Everything the filter keeps, as the bytes of its floats (so -0.0 and NaN payloads count too)."""
    P = kf.P  # (completes the covariance the last update left for later)
    floats = [kf.x0, kf.x1, kf.x2, kf.x3, *(P[i, j] for i in range(4) for j in range(i, 4))]
    est = kf.estimate
    floats += [est.alt_m, est.climb_mps, est.var_alt_m2, est.var_climb_m2s2]
    return struct.pack(f"<{len(floats)}d", *floats) + repr((kf.fused_count, kf.rejected_count, est.valid)).encode()


def _filters() -> tuple[ImuAltitudeKF, ImuAltitudeKF]:
    cfg = KfConfig(reset_after_s=0.05)
    a, b = ImuAltitudeKF(cfg, 0.35, 0.02, q_bias=1e-3), ImuAltitudeKF(cfg, 0.35, 0.02, q_bias=1e-3)
    for kf in (a, b):
        kf.keep_history(5)
    return a, b


@pytest.mark.parametrize("aided", [False, True])
@pytest.mark.parametrize("settles", [False, True])
def test_predict_fuse_baro_is_predict_then_fuse_baro(aided: bool, settles: bool) -> None:
    rng = np.random.default_rng(7)
    split, joined = _filters()
    split.aided = joined.aided = aided
    gate = HeightGate(0.04, 5.0)
    resets = 0
    for k in range(3000):
        dt = 0.01 if k < 1500 else 0.0025
        accel = 0.4 * math.sin(k / 90.0) + 0.2 * float(rng.standard_normal())
        alt = 3.0 + math.sin(k / 300.0) + 0.1 * float(rng.standard_normal())
        if 700 <= k < 720 or 2000 <= k < 2003:
            alt += 25.0  # an outlier burst: rejected, then (the first) a reset
        if k % 97 == 0:  # a tick without a sample
            split.predict(dt, accel)
            assert joined.predict_fuse_baro(dt, accel, None) is None
        else:
            split.predict(dt, accel)
            status = split.fuse_baro(alt)
            assert status == joined.predict_fuse_baro(dt, accel, alt)
            resets += status.reset
        if k % 13 == 0:
            for kf in (split, joined):
                kf.fuse_height(alt - 0.05, gate, delay_ticks=3)
                kf.fuse_climb(0.0, 0.01)
        if settles:
            joined.settle()
        if not settles or k % 50 == 0:  # (reading the covariance drops the prediction settle() made: read seldom)
            assert _state(split) == _state(joined), f"tick {k}"
    assert split.rejected_count > 10 and resets >= 2 and split.fused_count > 2000
