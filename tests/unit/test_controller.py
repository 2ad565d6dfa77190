import math

import pytest

from autopilot.core.controller import AltitudeController, PidGains, Setpoint
from autopilot.core.errors import ConfigError
from autopilot.core.model import VehicleModel

pytestmark = pytest.mark.unit

M = VehicleModel()


def ctrl(kp=0.5, ki=0.1, kd=1.3, imax=0.25):
    return AltitudeController(M, PidGains(kp, ki, kd, -imax, imax))


def test_literal_sequence_with_explicit_dt():
    c = ctrl(kp=0.5, ki=0.2, kd=1.0, imax=10.0)
    # tick 1: e_z = 2, e_v = -0.5, xi = 2*0.1 = 0.2
    u, t = c.update(8.0, 0.5, Setpoint(10.0), 0.1)
    assert t.p_mps2 == pytest.approx(1.0)
    assert t.integral_ms == pytest.approx(0.2)
    assert t.i_mps2 == pytest.approx(0.04)
    assert t.d_mps2 == pytest.approx(-0.5)
    assert t.accel_cmd_mps2 == pytest.approx(0.54)
    assert t.thrust_n == pytest.approx(2.5 * (9.81 + 0.54))
    assert u == pytest.approx(math.sqrt(2.5 * 10.35 / 30.0))
    # tick 2 with a different dt: e_z = 1, xi = 0.2 + 1*0.05 = 0.25
    u, t = c.update(9.0, 0.0, Setpoint(10.0), 0.05)
    assert t.integral_ms == pytest.approx(0.25)
    assert t.accel_cmd_mps2 == pytest.approx(0.5 + 0.2 * 0.25)
    # tick 3: negative error shrinks the integral
    u, t = c.update(11.0, 0.0, Setpoint(10.0), 0.1)
    assert t.integral_ms == pytest.approx(0.15)
    assert t.accel_cmd_mps2 == pytest.approx(-0.5 + 0.2 * 0.15)


def test_integral_clamp_and_zero_error_hover():
    c = ctrl(kp=0.5, ki=1.0, kd=0.0, imax=0.3)
    for _ in range(100):
        _, t = c.update(9.0, 0.0, Setpoint(10.0), 0.1)
    assert t.integral_ms == pytest.approx(0.3)
    c.reset()
    u, t = c.update(10.0, 0.0, Setpoint(10.0), 0.01)
    assert u == pytest.approx(M.u_hover)  # gravity feed-forward alone holds hover


def test_thrust_clamped_to_limits():
    c = ctrl(kp=10.0)
    u, t = c.update(0.0, 0.0, Setpoint(100.0), 0.01)
    assert t.saturation == 1 and t.thrust_n == pytest.approx(3 * M.weight_n)
    assert u == pytest.approx(M.u_max)
    c.reset()
    u, t = c.update(100.0, 0.0, Setpoint(0.0), 0.01)
    assert t.saturation == -1 and t.thrust_n == 0.0 and u == 0.0


def test_anti_windup_integrator_only_shrinks_while_saturated():
    c = ctrl(kp=10.0, ki=1.0, kd=0.0, imax=100.0)
    for _ in range(50):
        _, t = c.update(0.0, 0.0, Setpoint(100.0), 0.1)
        assert t.saturation == 1
    assert t.integral_ms == 0.0  # never grew while saturated high
    # Error reverses (overshoot): the integrator may move toward zero and beyond only when unsaturated.
    c.integral_ms = 5.0
    _, t = c.update(0.0, 0.0, Setpoint(100.0), 0.1)
    assert t.integral_ms == 5.0
    _, t = c.update(100.5, 0.0, Setpoint(100.0), 0.1)
    assert t.integral_ms == pytest.approx(4.95)


def test_derivative_acts_on_measurement_not_on_setpoint_step():
    c = ctrl(kp=0.0, ki=0.0, kd=1.0)
    _, t1 = c.update(0.0, 0.0, Setpoint(0.0), 0.01)
    _, t2 = c.update(0.0, 0.0, Setpoint(10.0), 0.01)  # a setpoint step
    assert t1.d_mps2 == 0.0 and t2.d_mps2 == 0.0
    _, t3 = c.update(0.0, 2.0, Setpoint(10.0), 0.01)
    assert t3.d_mps2 == pytest.approx(-2.0)


@pytest.mark.parametrize("field", ["alt", "climb", "sp", "dt"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_input_refused_previous_command_held(field, bad):
    c = ctrl()
    u0, _ = c.update(9.0, 0.0, Setpoint(10.0), 0.01)
    xi0 = c.integral_ms
    args = {"alt": 9.0, "climb": 0.0, "sp": Setpoint(10.0), "dt": 0.01}
    args[field] = Setpoint(bad) if field == "sp" else bad
    u, t = c.update(args["alt"], args["climb"], args["sp"], args["dt"])
    assert not t.valid
    assert u == u0 and math.isfinite(u)
    assert c.integral_ms == xi0
    assert c.refused_count == 1


def test_zero_dt_refused():
    c = ctrl()
    u, t = c.update(9.0, 0.0, Setpoint(10.0), 0.0)
    assert not t.valid and u == pytest.approx(M.u_hover)


def test_bad_gains_raise_config_error():
    with pytest.raises(ConfigError):
        PidGains(-1.0, 0.0, 0.0, -1.0, 1.0)
    with pytest.raises(ConfigError):
        PidGains(1.0, 0.0, 0.0, 1.0, -1.0)
    with pytest.raises(ConfigError):
        PidGains(math.nan, 0.0, 0.0, -1.0, 1.0)
