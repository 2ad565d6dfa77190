import numpy as np
import pytest

from autopilot.core.design import discretise, linearise, lqe
from autopilot.core.errors import ConfigError
from autopilot.core.estimator import AltitudeKF, KfConfig
from autopilot.core.model import VehicleModel

pytestmark = pytest.mark.unit

PAPER_K = np.array([3.8608, 2.4528])


def test_hover_input_and_jacobian_match_design_doc():
    model = VehicleModel()
    lin = linearise(model)
    assert abs(model.u_hover - 0.9042) < 1e-4
    np.testing.assert_allclose(lin.A, [[0.0, 1.0], [0.0, -0.2]], atol=1e-12)
    assert lin.B[0, 0] == 0.0 and abs(lin.B[1, 0] - 21.70) < 5e-3
    np.testing.assert_array_equal(lin.C, [[1.0, 0.0]])
    np.testing.assert_array_equal(lin.D, [[0.0]])


def test_lqe_reproduces_paper_gain():
    lin = linearise(VehicleModel())
    res = lqe(lin.A, np.eye(2), lin.C, 0.1 * np.eye(2), 0.01)
    assert np.max(np.abs(res.K[:, 0] - PAPER_K)) < 5e-4
    assert np.all(np.real(res.poles) < 0.0)
    # The Riccati residual is zero: A P + P A' - P C' R^-1 C P + Q = 0.
    P = res.P
    resid = lin.A @ P + P @ lin.A.T - P @ lin.C.T @ lin.C @ P / 0.01 + 0.1 * np.eye(2)
    assert np.max(np.abs(resid)) < 1e-9


def test_lqe_gain_depends_on_r():
    lin = linearise(VehicleModel())
    k_small = lqe(lin.A, np.eye(2), lin.C, 0.1 * np.eye(2), 1e-6).K
    k_large = lqe(lin.A, np.eye(2), lin.C, 0.1 * np.eye(2), 1e4).K
    assert k_small[0, 0] > 100 * k_large[0, 0]


@pytest.mark.parametrize("bad", [dict(R=0.0), dict(R=-1.0), dict(C=[[1.0, 0.0, 0.0]]), dict(Q=np.eye(3))])
def test_lqe_refuses_bad_shapes_and_values(bad):
    lin = linearise(VehicleModel())
    args = dict(A=lin.A, G=np.eye(2), C=lin.C, Q=0.1 * np.eye(2), R=0.01)
    args.update(bad)
    with pytest.raises(ConfigError):
        lqe(**args)


def test_discrete_gain_over_dt_tends_to_continuous_gain():
    kf = AltitudeKF(VehicleModel(), KfConfig())
    errors = []
    for dt in (1e-2, 1e-3, 1e-4):
        k_d = kf.steady_state_gain(dt)[:, 0] / dt
        errors.append(np.max(np.abs(k_d - PAPER_K) / PAPER_K))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-3


def test_discretise_matches_series_for_small_dt():
    lin = linearise(VehicleModel())
    dt = 1e-3
    F, B_d, Q_d, R_d = discretise(lin, 0.1 * np.eye(2), 0.01, dt)
    np.testing.assert_allclose(F, np.eye(2) + lin.A * dt, atol=1e-6)
    c, b = 0.2, lin.B[1, 0]
    exact_b = [b * (dt - (1 - np.exp(-c * dt)) / c) / c, b * (1 - np.exp(-c * dt)) / c]
    np.testing.assert_allclose(B_d[:, 0], exact_b, rtol=1e-9)
    np.testing.assert_allclose(Q_d, 0.1 * np.eye(2) * dt, atol=1e-7)
    assert R_d[0, 0] == pytest.approx(0.01 / dt)
    with pytest.raises(ConfigError):
        discretise(lin, 0.1 * np.eye(2), 0.01, 0.0)
