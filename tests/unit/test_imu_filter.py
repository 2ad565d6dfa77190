"""The IMU-predicting filter [alt, climb, baro bias, accel bias] held to filterpy's KalmanFilter tick by tick."""

import math

import numpy as np
import pytest

from autopilot.core.estimator import KfConfig
from autopilot.core.fusion import HeightGate
from autopilot.core.imu_filter import ImuAltitudeKF

pytestmark = pytest.mark.unit

ACC_NSE, ABIAS_NSE, Q_BIAS = 0.35, 0.02, 1e-3
H_BARO = np.array([[1.0, 0.0, 1.0, 0.0]])
H_ALT = np.array([[1.0, 0.0, 0.0, 0.0]])
H_CLIMB = np.array([[0.0, 1.0, 0.0, 0.0]])


def model(dt):
    """F, B, Q of the module doc, built as matrices (not the filter's written-out floats)."""
    F = np.eye(4)
    F[0, 1], F[0, 3], F[1, 3] = dt, -0.5 * dt * dt, -dt
    B = np.array([[0.5 * dt * dt], [dt], [0.0], [0.0]])
    g = np.array([[0.5 * dt], [1.0], [0.0], [0.0]])
    Q = (ACC_NSE * dt) ** 2 * (g @ g.T)
    Q[2, 2] = Q_BIAS * dt
    Q[3, 3] = (ABIAS_NSE * dt) ** 2
    return F, B, Q


def initial_p(kf):
    c = kf.config
    return np.diag([c.init_var_alt_m2, c.init_var_climb_m2s2, kf.init_var_bias_m2, kf.init_var_abias])


def passes(y, s, gate):
    return y * y / s / gate.gate_nis <= 1.0


def truth_profile(n, dt):
    """Climb to 12 m, hold, descend: the true acceleration (m/s²) and the altitude it gives."""
    t = np.arange(n) * dt
    acc = 0.8 * np.sin(2 * np.pi * t / 40.0) + 0.3 * np.sin(2 * np.pi * t / 7.0)
    climb = np.cumsum(acc) * dt
    alt = np.cumsum(climb) * dt
    return acc, alt + 5.0, climb


def test_imu_filter_gives_filterpys_numbers():
    """10 000 ticks: an accelerometer with a bias (0.3 m/s², drifting) and noise, the barometer every tick with a
    drift, GPS every 20th tick 150 ms late, the rangefinder below 8 m (a reset when it comes into range), the
    zero-velocity update on a stretch, a baro outlier burst rejected and one long enough to reset (unaided, then
    aided), a GPS outlier, another dt."""
    from filterpy.kalman import KalmanFilter

    cfg = KfConfig()
    kf = ImuAltitudeKF(cfg, ACC_NSE, ABIAS_NSE, q_bias=Q_BIAS)
    delay = 15
    kf.keep_history(delay)
    ref = KalmanFilter(dim_x=4, dim_z=1, dim_u=1)
    ref.x = np.zeros((4, 1))
    ref.P = initial_p(kf)
    hist, corr = [], 0.0
    gps_gate, rng_gate = HeightGate(0.04, 25.0), HeightGate(0.0025, 25.0)
    g = np.random.default_rng(7)
    n = 10000
    acc, alt, _ = truth_profile(n, 0.01)
    worst, counts = 0.0, {"gps": 0, "rng": 0, "zv": 0, "reset": 0, "rejected": 0}
    in_range, rejected_for = False, 0.0
    for k in range(n):
        dt = 0.02 if 5000 <= k < 5100 else 0.01
        if k:
            a_m = float(acc[k]) + 0.3 + 1e-5 * k + 0.1 * float(g.standard_normal())
            kf.predict(dt, a_m)
            F, B, Q = model(dt)
            ref.predict(u=np.array([[a_m]]), B=B, F=F, Q=Q)
            hist.append(ref.x[0, 0] - corr)
        x_before = ref.x.copy()
        kf.aided = 8000 <= k < 9000
        z = alt[k] + 0.0002 * k + 0.1 * float(g.standard_normal())
        z += 30.0 if (3000 <= k < 3005 or 6000 <= k < 6400 or 8500 <= k < 8850) else 0.0
        st = kf.fuse_baro(z)
        # The reference's own gate and reset timer (the module doc's rules), decided on filterpy's numbers.
        y = z - float((H_BARO @ ref.x)[0, 0])
        s = float((H_BARO @ ref.P @ H_BARO.T)[0, 0]) + cfg.r_alt / dt
        if y * y / s / cfg.gate_nis > 1.0:
            assert not st.accepted, k
            counts["rejected"] += 1
            rejected_for += dt
            if rejected_for >= cfg.reset_after_s:
                assert st.reset, k
                rejected_for = 0.0
                counts["reset"] += 1
                x = ref.x[:, 0]
                if kf.aided:
                    ref.x[2, 0] = z - x[0]
                    ref.P[2, :] = ref.P[:, 2] = 0.0
                    ref.P[2, 2] = kf.init_var_bias_m2
                else:
                    ref.x = np.array([[z - x[2]], [x[1]], [x[2]], [x[3]]])
                    ref.P = initial_p(kf)
                    hist.clear()
                    corr = 0.0
                    x_before = ref.x.copy()
        else:
            assert st.accepted, k
            rejected_for = 0.0
            ref.update(np.array([[z]]), R=np.array([[cfg.r_alt / dt]]), H=H_BARO)
        if 1000 <= k < 1200:  # a zero-velocity stretch (the truth is not still: the fusion's numbers are the test)
            kf.fuse_climb(0.0, 0.01)
            ref.update(np.array([[0.0]]), R=np.array([[0.01]]), H=H_CLIMB)
            counts["zv"] += 1
        if k % 20 == 0 and k > delay and len(hist) > delay:
            zg = alt[k - delay] + 0.2 * float(g.standard_normal()) + (40.0 if k == 7000 else 0.0)
            st = kf.fuse_height(zg, gps_gate, delay)
            then = hist[-1 - delay] + corr + ref.x[0, 0] - x_before[0, 0]
            assert st.accepted == (passes(zg - then, ref.P[0, 0] + gps_gate.var_m2, gps_gate) and k != 7000), k
            if st.accepted:
                counts["gps"] += 1
                ref.update(np.array([[zg - then + ref.x[0, 0]]]), R=np.array([[gps_gate.var_m2]]), H=H_ALT)
        if k % 5 == 0:
            valid = alt[k] < 8.0
            zr = alt[k] + 0.05 * float(g.standard_normal())
            if valid and not in_range:
                kf.reset_height(zr, rng_gate.var_m2)
                delta = zr - ref.x[0, 0]
                P, r = ref.P.copy(), rng_gate.var_m2
                v, c, c3 = P[0, 0] + 2 * P[0, 2] + P[2, 2], P[0, 1] + P[1, 2], P[0, 3] + P[2, 3]
                ref.x[0, 0] += delta
                ref.x[2, 0] -= delta
                ref.P = np.array([[r, 0.0, -r, 0.0], [0.0, P[1, 1], c, P[1, 3]], [-r, c, v + r, c3],
                                  [0.0, P[1, 3], c3, P[3, 3]]])  # fmt: skip
            elif valid:
                ok = kf.fuse_height(zr, rng_gate).accepted
                assert ok == passes(zr - ref.x[0, 0], ref.P[0, 0] + rng_gate.var_m2, rng_gate), k
                if ok:
                    ref.update(np.array([[zr]]), R=np.array([[rng_gate.var_m2]]), H=H_ALT)
                    counts["rng"] += 1
            in_range = valid
        corr += ref.x[0, 0] - x_before[0, 0]
        worst = max(worst, float(np.max(np.abs(kf.x - ref.x[:, 0]))), float(np.max(np.abs(kf.P - ref.P))))
    print(f"\nmax |diff| vs filterpy: {worst:.3g}; {counts}")
    assert counts["gps"] > 300 and counts["rng"] > 50 and counts["zv"] == 200, counts
    assert counts["reset"] >= 3 and counts["rejected"] > 900, counts
    assert kf.rejected_count == counts["rejected"]
    assert worst < 1e-9, worst
    # The accelerometer's bias (0.3 m/s² and its drift) is found.
    assert abs(kf.accel_bias_mps2 - (0.3 + 1e-5 * n)) < 0.1, kf.accel_bias_mps2


def converged(n=500):
    kf = ImuAltitudeKF(KfConfig(), ACC_NSE, ABIAS_NSE)
    for k in range(n):
        if k:
            kf.predict(0.01, 0.0)
        kf.fuse_baro(0.0)
    return kf


def test_accelerometer_bias_is_learnt_at_rest_with_the_baro_as_reference():
    g = np.random.default_rng(2)
    kf = ImuAltitudeKF(KfConfig(), ACC_NSE, ABIAS_NSE)
    for k in range(6000):
        if k:
            kf.predict(0.01, -0.4 + 0.1 * float(g.standard_normal()))
        kf.fuse_baro(0.1 * float(g.standard_normal()))
        kf.fuse_climb(0.0, 0.01)
    assert abs(kf.accel_bias_mps2 + 0.4) < 0.05
    assert abs(kf.estimate.climb_mps) < 0.05 and abs(kf.estimate.alt_m) < 0.3
    # Without another height source the baro bias does not wander: the altitude's variance stays bounded.
    assert abs(kf.bias_m) < 0.01 and kf.estimate.var_alt_m2 < 0.1


def test_zero_velocity_stops_a_creeping_climb_estimate():
    kf = converged()
    kf.x1 = -0.5  # the climb estimate at a touchdown
    for _ in range(50):
        kf.predict(0.01, 0.0)
        kf.fuse_baro(0.0)
        kf.fuse_climb(0.0, 0.01)
    assert abs(kf.estimate.climb_mps) < 0.05


def test_non_finite_and_gated_measurements_are_refused():
    kf = converged()
    before = kf.x.copy()
    for bad in (math.nan, math.inf):
        assert not kf.fuse_baro(bad).accepted
    assert not kf.fuse_height(math.nan, HeightGate(0.04, 25.0)).accepted
    st = kf.fuse_height(50.0, HeightGate(0.04, 25.0))
    assert not st.accepted and st.test_ratio > 1.0
    assert np.array_equal(kf.x, before)
    assert kf.rejected_count == 2


def test_bad_settings_are_refused():
    from autopilot.core.errors import ConfigError

    with pytest.raises(ConfigError):
        ImuAltitudeKF(KfConfig(), 0.0, ABIAS_NSE)
    with pytest.raises(ConfigError):
        ImuAltitudeKF(KfConfig(), ACC_NSE, -1.0)
