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


EVENTS = {"missing": 2000, "outliers": 3600, "variance": 5200, "dt": 6800, "reset": 8400}


def run_sequence(kf, rng_seed=9, n=10000):
    """Noisy ticks with, ~16 s apart: missing samples, an outlier burst, an explicit variance, another dt, a reset."""
    rng = np.random.default_rng(rng_seed)
    model = VehicleModel()
    ev = EVENTS
    out = []
    for k in range(n):
        dt = 0.02 if ev["dt"] <= k < ev["dt"] + 100 else 0.01
        kf.predict(dt, model.u_hover + 0.02 * float(rng.standard_normal()))
        z = 0.1 * float(rng.standard_normal())
        if ev["missing"] <= k < ev["missing"] + 10:
            z = math.nan
        elif ev["outliers"] <= k < ev["outliers"] + 5:
            z += 20.0  # rejected by the gate
        if k == ev["reset"]:
            kf.reset(0.5)
        kf.fuse_baro(z, var_m2=2.0 if k == ev["variance"] else None)
        e = kf.estimate
        out.append((e.alt_m, e.climb_mps, e.var_alt_m2, e.var_climb_m2s2, kf.steady))
    return out


def test_steady_state_path_gives_the_full_filters_numbers(monkeypatch):
    steady = run_sequence(AltitudeKF(VehicleModel(), KfConfig()))
    import autopilot.core.estimator as est_mod

    monkeypatch.setattr(est_mod, "STEADY_RTOL", -1.0)  # never converged: filterpy's full equations every tick
    full = run_sequence(AltitudeKF(VehicleModel(), KfConfig()))
    assert not any(s[4] for s in full)
    flags = [s[4] for s in steady]
    # The steady path engages once P has converged, drops out at each disturbance and comes back after it.
    for k in EVENTS.values():
        assert flags[k - 1] and not flags[k], k
    assert flags[-1]
    assert sum(flags) > 2000
    worst = max(max(abs(a - b) for a, b in zip(s[:4], f[:4])) for s, f in zip(steady, full))
    assert worst < 1e-12
