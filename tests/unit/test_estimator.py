import math

import numpy as np
import pytest

from autopilot.core.design import discretise, linearise
from autopilot.core.estimator import AltitudeKF, KfConfig
from autopilot.core.model import VehicleModel

pytestmark = pytest.mark.unit


def hand_written_kf(meas, inputs, dt, model, cfg):
    """The Kalman equations written out by hand: predict x = F x + B du, P = F P F' + Q; Joseph update."""
    lin = linearise(model)
    F, B, Q, R = discretise(lin, np.diag([cfg.q_alt, cfg.q_climb]), cfg.r_alt, dt)
    H = np.array([[1.0, 0.0]])
    x = np.zeros((2, 1))
    P = np.diag([cfg.init_var_alt_m2, cfg.init_var_climb_m2s2])
    out = []
    for k, (z, u) in enumerate(zip(meas, inputs)):
        if k:
            du = (model.thrust_coeff_n * u * u - model.weight_n) / (2 * model.thrust_coeff_n * lin.u_eq)
            x = F @ x + B * du
            P = F @ P @ F.T + Q
        S = H @ P @ H.T + R
        K = P @ H.T / S[0, 0]
        x = x + K * (z - x[0, 0])
        I_KH = np.eye(2) - K @ H
        P = I_KH @ P @ I_KH.T + K @ R @ K.T
        out.append((x[0, 0], x[1, 0], P.copy()))
    return out


def test_filter_matches_hand_written_equations():
    model, cfg, dt = VehicleModel(), KfConfig(), 0.01
    rng = np.random.default_rng(5)
    n = 300
    meas = np.cumsum(rng.normal(0.01, 0.05, n))
    inputs = model.u_hover + rng.normal(0.0, 0.05, n)
    ref = hand_written_kf(meas, inputs, dt, model, cfg)
    kf = AltitudeKF(model, cfg)
    for k in range(n):
        if k:
            kf.predict(dt, float(inputs[k]))
        st = kf.fuse_baro(float(meas[k]))
        assert st.accepted
        e = kf.estimate
        assert abs(e.alt_m - ref[k][0]) < 1e-9
        assert abs(e.climb_mps - ref[k][1]) < 1e-9
        assert np.max(np.abs(kf.P - ref[k][2])) < 1e-9


def converged_filter(n=200):
    kf = AltitudeKF(VehicleModel(), KfConfig())
    for k in range(n):
        if k:
            kf.predict(0.01, VehicleModel().u_hover)
        kf.fuse_baro(0.0)
    return kf


def test_gate_rejects_a_20_m_outlier_and_counts_it():
    kf = converged_filter()
    before = kf.estimate
    st = kf.fuse_baro(20.0)
    assert not st.accepted
    assert st.test_ratio > 1.0
    assert st.rejected_count == 1
    assert kf.estimate.alt_m == before.alt_m
    # A normal sample is still accepted afterwards.
    kf.predict(0.01, VehicleModel().u_hover)
    assert kf.fuse_baro(0.05).accepted


def test_non_finite_measurement_is_refused():
    kf = converged_filter()
    for bad in (math.nan, math.inf, -math.inf):
        st = kf.fuse_baro(bad)
        assert not st.accepted
    assert kf.rejected_count == 3
    assert math.isfinite(kf.estimate.alt_m)


def test_persistent_rejection_resets_to_measurement():
    kf = converged_filter()
    model = VehicleModel()
    reset = False
    for _ in range(int(KfConfig().reset_after_s / 0.01) + 5):
        kf.predict(0.01, model.u_hover)
        if kf.fuse_baro(50.0).reset:
            reset = True
            break
    assert reset
    assert kf.estimate.alt_m == pytest.approx(50.0)


def test_equivalent_input_is_exact_thrust():
    model = VehicleModel()
    kf = AltitudeKF(model)
    b = kf.lin.B[1, 0]
    for u in (0.0, 0.5, model.u_hover, 1.2):
        assert b * kf.equivalent_input(u) == pytest.approx((model.thrust_n(u) - model.weight_n) / model.mass_kg)


def test_filter_gives_filterpys_numbers_through_every_event():
    """filterpy's KalmanFilter side by side, 10 000 ticks: missing samples, an outlier burst, an explicit
    variance, another dt, a reset, and a rejection burst long enough to reset to the measurement."""
    from filterpy.kalman import KalmanFilter

    model, cfg = VehicleModel(), KfConfig()
    lin = linearise(model)
    q_c = np.diag([cfg.q_alt, cfg.q_climb])
    kf = AltitudeKF(model, cfg)
    ref = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    ref.H = np.array([[1.0, 0.0]])

    def ref_reset(alt, climb):
        ref.x = np.array([[alt], [climb]])
        ref.P = np.diag([cfg.init_var_alt_m2, cfg.init_var_climb_m2s2])

    ref_reset(0.0, 0.0)
    missing, outliers, variance, other_dt, reset_at, step_at = 2000, 3600, 5200, 6800, 8400, 9000
    rng = np.random.default_rng(9)
    worst, resets, rejected = 0.0, [], 0
    discrete = {dt: discretise(lin, q_c, cfg.r_alt, dt) for dt in (0.01, 0.02)}  # the two dts, each done once
    for k in range(10000):
        dt = 0.02 if other_dt <= k < other_dt + 100 else 0.01
        F, B, Q, R = discrete[dt]
        u = model.u_hover + 0.02 * float(rng.standard_normal())
        du = (model.thrust_coeff_n * u * u - model.weight_n) / (2 * model.thrust_coeff_n * lin.u_eq)
        kf.predict(dt, u)
        ref.predict(u=np.array([[du]]), B=B, F=F, Q=Q)
        z = 0.1 * float(rng.standard_normal())
        bad = False
        if missing <= k < missing + 10:
            z, bad = math.nan, True
        elif outliers <= k < outliers + 5:
            z, bad = z + 20.0, True
        elif k >= step_at:
            z, bad = z + 50.0, not resets  # a 50 m step: rejected until the filter resets to it
        if k == reset_at:
            kf.reset(0.5)
            ref_reset(0.5, 0.0)
        var = 2.0 if k == variance else None
        st = kf.fuse_baro(z, var_m2=var)
        if st.reset:
            resets.append(k)
            ref_reset(z, float(ref.x[1, 0]))
        elif not bad:
            assert st.accepted, k
            ref.update(np.array([[z]]), R=R if var is None else np.array([[var]]))
        else:
            assert not st.accepted, k
            rejected += 1
        e = kf.estimate
        worst = max(
            worst, abs(e.alt_m - ref.x[0, 0]), abs(e.climb_mps - ref.x[1, 0]), float(np.max(np.abs(kf.P - ref.P)))
        )
    # The step resets the filter once, when reset_after_s of rejections have run up; it then follows the step.
    assert len(resets) == 1 and step_at + 299 <= resets[0] <= step_at + 301, resets
    assert rejected == 10 + 5 + resets[0] - step_at
    assert abs(kf.estimate.alt_m - 50.0) < 0.2
    assert worst < 1e-12, worst
