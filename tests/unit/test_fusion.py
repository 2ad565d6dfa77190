"""The three-state filter [alt, climb, baro bias] held to filterpy's KalmanFilter tick by tick."""

import math

import numpy as np
import pytest

from autopilot.core.design import discretise, linearise
from autopilot.core.estimator import KfConfig
from autopilot.core.fusion import AltitudeKF3, HeightGate
from autopilot.core.model import VehicleModel

pytestmark = pytest.mark.unit

Q_BIAS = 1e-3
H_BARO = np.array([[1.0, 0.0, 1.0]])
H_ALT = np.array([[1.0, 0.0, 0.0]])


_CACHE: dict = {}


def matrices(lin, cfg, dt):
    if dt not in _CACHE:
        _CACHE[dt] = _matrices(lin, cfg, dt)
    return _CACHE[dt]


def _matrices(lin, cfg, dt):
    F2, B2, Q2, R = discretise(lin, np.diag([cfg.q_alt, cfg.q_climb]), cfg.r_alt, dt)
    F, B, Q = np.eye(3), np.zeros((3, 1)), np.zeros((3, 3))
    F[:2, :2], B[:2], Q[:2, :2], Q[2, 2] = F2, B2, Q2, Q_BIAS * dt
    return F, B, Q, R


def test_three_state_filter_gives_filterpys_numbers():
    """10 000 ticks: baro every tick (a drifting one), GPS every 20th tick 150 ms late, the rangefinder below 8 m
    with a reset when it comes into range, a GPS outlier and a baro outlier burst rejected, another dt."""
    from filterpy.kalman import KalmanFilter

    model, cfg = VehicleModel(), KfConfig()
    lin = linearise(model)
    kf = AltitudeKF3(model, cfg, q_bias=Q_BIAS)
    delay = 15
    kf.keep_history(delay)
    ref = KalmanFilter(dim_x=3, dim_z=1, dim_u=1)
    ref.x = np.zeros((3, 1))
    ref.P = np.diag([cfg.init_var_alt_m2, cfg.init_var_climb_m2s2, kf.init_var_bias_m2])
    hist, corr = [], 0.0  # the reference's own altitude history, as the module doc describes it
    gps_gate, rng_gate = HeightGate(0.04, 25.0), HeightGate(0.0025, 25.0)
    rng = np.random.default_rng(3)
    truth = np.concatenate([np.linspace(0, 12, 3000), np.full(4000, 12.0), np.linspace(12, 0, 3000)])
    worst, n_gps, n_rng, in_range, resets = 0.0, 0, 0, False, 0
    for k in range(10000):
        dt = 0.02 if 5000 <= k < 5100 else 0.01
        F, B, Q, R = matrices(lin, cfg, dt)
        u = model.u_hover + 0.02 * float(rng.standard_normal())
        du = (model.thrust_coeff_n * u * u - model.weight_n) / (2 * model.thrust_coeff_n * lin.u_eq)
        if k:
            kf.predict(dt, u)
            ref.predict(u=np.array([[du]]), B=B, F=F, Q=Q)
            hist.append(ref.x[0, 0] - corr)
        x_before = ref.x.copy()
        z = truth[k] + 0.0002 * k + 0.1 * float(rng.standard_normal())
        if 7000 <= k < 7005:
            z += 30.0
        st = kf.fuse_baro(z)
        if 7000 <= k < 7005:
            assert not st.accepted
        else:
            assert st.accepted, k
            ref.update(np.array([[z]]), R=R, H=H_BARO)
        if k % 20 == 0 and k > delay:
            zg = truth[k - delay] + 0.2 * float(rng.standard_normal()) + (40.0 if k == 6000 else 0.0)
            st = kf.fuse_height(zg, gps_gate, delay)
            then = hist[-1 - delay] + corr + ref.x[0, 0] - x_before[0, 0]  # every correction so far
            if k == 6000:
                assert not st.accepted
            else:
                assert st.accepted, k
                n_gps += 1
                ref.update(np.array([[zg - then + ref.x[0, 0]]]), R=np.array([[gps_gate.var_m2]]), H=H_ALT)
        if k % 5 == 0:
            valid = truth[k] < 8.0
            zr = truth[k] + 0.05 * float(rng.standard_normal())
            if valid and not in_range:
                kf.reset_height(zr, rng_gate.var_m2)
                delta = zr - ref.x[0, 0]
                P = ref.P
                v, c = P[0, 0] + 2 * P[0, 2] + P[2, 2], P[0, 1] + P[1, 2]
                ref.x[0, 0] += delta
                ref.x[2, 0] -= delta
                ref.P = np.array([[rng_gate.var_m2, 0.0, -rng_gate.var_m2], [0.0, P[1, 1], c],
                                  [-rng_gate.var_m2, c, v + rng_gate.var_m2]])  # fmt: skip
                resets += 1
            elif valid:
                assert kf.fuse_height(zr, rng_gate).accepted, k
                ref.update(np.array([[zr]]), R=np.array([[rng_gate.var_m2]]), H=H_ALT)
                n_rng += 1
            in_range = valid
        corr += ref.x[0, 0] - x_before[0, 0]
        worst = max(worst, float(np.max(np.abs(kf.x - ref.x[:, 0]))), float(np.max(np.abs(kf.P - ref.P))))
    assert n_gps > 400 and n_rng > 700 and resets == 2, (n_gps, n_rng, resets)
    assert worst < 1e-10, worst
    # The bias (0.02 m/s of drift, less what was zeroed) is tracked.
    assert abs(kf.bias_m - 0.0002 * 9999) < 0.3


def test_bias_is_estimated_from_gps_and_altitude_stays_on_truth():
    model = VehicleModel()
    kf = AltitudeKF3(model, KfConfig(), q_bias=Q_BIAS)
    rng = np.random.default_rng(1)
    gate = HeightGate(0.04, 25.0)
    for k in range(15000):
        if k:
            kf.predict(0.01, model.u_hover)
        kf.fuse_baro(5.0 + 0.02 * k * 0.01 + 0.1 * float(rng.standard_normal()))
        if k % 20 == 0:
            kf.fuse_height(5.0 + 0.2 * float(rng.standard_normal()), gate)
    assert abs(kf.estimate.alt_m - 5.0) < 0.3
    assert abs(kf.bias_m - 3.0) < 0.3


def test_non_finite_and_gated_heights_are_refused():
    kf = AltitudeKF3(VehicleModel())
    for _ in range(100):
        kf.predict(0.01, VehicleModel().u_hover)
        kf.fuse_baro(0.0)
    before = kf.x.copy()
    assert not kf.fuse_height(math.nan, HeightGate(0.04, 25.0)).accepted
    st = kf.fuse_height(50.0, HeightGate(0.04, 25.0))
    assert not st.accepted and st.test_ratio > 1.0
    assert np.array_equal(kf.x, before)
