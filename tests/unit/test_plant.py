import math

import numpy as np
import pytest

from autopilot.core.baro_alt import BaroZero, pressure_altitude_m
from sim_bridge.plant.baro import BaroConfig, Barometer, isa_pressure_hpa
from sim_bridge.plant.dynamics import PlantParams, VerticalPlant
from sim_bridge.plant.streams import NORMAL_BLOCK

pytestmark = pytest.mark.unit
P = PlantParams()


def test_hover_at_u_eq_stays_put():
    plant = VerticalPlant(alt_m=10.0)
    for _ in range(2000):
        plant.step(P.u_hover, 0.01)
    assert abs(plant.alt_m - 10.0) < 1e-9 and abs(plant.climb_mps) < 1e-9
    assert plant.time_s == pytest.approx(20.0)


def test_free_fall_with_drag_matches_closed_form():
    plant = VerticalPlant(alt_m=1000.0)
    m, g, b = P.mass_kg, P.gravity_mps2, P.drag_nspm
    for _ in range(500):
        plant.step(0.0, 0.01)
    t = 5.0
    v_term = m * g / b
    v = -v_term * (1 - math.exp(-b * t / m))
    z = 1000.0 - v_term * (t - m / b * (1 - math.exp(-b * t / m)))
    assert plant.climb_mps == pytest.approx(v, abs=1e-9)
    assert plant.alt_m == pytest.approx(z, abs=1e-8)


def test_ground_contact_no_sinking_and_lift_off_only_above_weight():
    plant = VerticalPlant(alt_m=0.0)
    for _ in range(100):
        s = plant.step(0.0, 0.01)
    assert s.alt_m == 0.0 and s.climb_mps == 0.0 and s.on_ground
    for _ in range(100):
        s = plant.step(P.u_hover * 0.999, 0.01)  # just below the weight
    assert s.alt_m == 0.0 and s.on_ground
    for _ in range(100):
        s = plant.step(P.u_hover * 1.05, 0.01)
    assert s.alt_m > 0.0 and s.climb_mps > 0.0 and not s.on_ground


def test_falling_vehicle_stops_at_ground():
    plant = VerticalPlant(alt_m=2.0)
    for _ in range(300):
        s = plant.step(0.0, 0.01)
    assert s.alt_m == 0.0 and s.climb_mps == 0.0


def test_command_clamped_and_nan_means_motors_off():
    plant = VerticalPlant(alt_m=5.0)
    assert plant.clamp_u(10.0) == pytest.approx(P.u_max)
    assert plant.clamp_u(-1.0) == 0.0
    assert plant.clamp_u(math.nan) == 0.0
    s = plant.step(10.0, 0.01)
    assert s.thrust_n == pytest.approx(3 * P.mass_kg * P.gravity_mps2)


def test_disturbance_force_moves_vehicle():
    plant = VerticalPlant(alt_m=10.0, disturbance=lambda t: 2.5 if t < 1.0 else 0.0)
    for _ in range(100):
        plant.step(P.u_hover, 0.01)
    assert plant.climb_mps > 0.9  # ~1 m/s² for 1 s, less drag


def test_isa_round_trip_and_sea_level():
    assert isa_pressure_hpa(0.0) == pytest.approx(1013.25)
    for h in (0.0, 10.0, 500.0, 3000.0):
        assert pressure_altitude_m(isa_pressure_hpa(h)) == pytest.approx(h, abs=1e-3)
    assert math.isnan(pressure_altitude_m(math.nan)) and math.isnan(pressure_altitude_m(-1.0))


def test_baro_noise_is_seeded_and_has_configured_std():
    def readings(seed):
        baro = Barometer(np.random.default_rng(seed), BaroConfig(noise_std_m=0.1))
        return np.array([pressure_altitude_m(baro.read(10.0, 0.01).press_hpa) for _ in range(4000)])

    a, b = readings(3), readings(3)
    np.testing.assert_array_equal(a, b)
    assert np.std(a) == pytest.approx(0.1, rel=0.05)
    assert np.mean(a) == pytest.approx(10.0, abs=0.01)
    assert not np.array_equal(a, readings(4))


def test_baro_draws_its_noise_in_blocks_as_one_draw_a_call_would():
    """The block draws (sim_bridge.plant.streams.normals) against the sequence of one ``standard_normal()`` a draw,
    the bias's walk and the noise interleaved, across three blocks: the same readings to the bit."""
    cfg = BaroConfig(noise_std_m=0.1, bias_drift_mps=0.05)
    baro, ref = Barometer(np.random.default_rng(7), cfg), np.random.default_rng(7)
    bias = 0.0
    for k in range(3 * NORMAL_BLOCK // 2 + 5):
        alt = 0.01 * k
        got = baro.read(alt, 0.01)
        bias += cfg.bias_drift_mps * math.sqrt(0.01) * float(ref.standard_normal())
        h = alt + bias + cfg.noise_std_m * float(ref.standard_normal())
        assert got.alt_amsl_m == h and got.press_hpa == isa_pressure_hpa(h), k


def test_baro_quantisation_and_drift():
    baro = Barometer(np.random.default_rng(1), BaroConfig(noise_std_m=0.0, quant_hpa=0.12))
    p = baro.read(3.0, 0.01).press_hpa
    assert abs(p / 0.12 - round(p / 0.12)) < 1e-9
    drift = Barometer(np.random.default_rng(1), BaroConfig(noise_std_m=0.0, bias_drift_mps=0.1))
    for _ in range(10000):
        drift.read(0.0, 0.01)
    assert drift.bias_m != 0.0


def test_ground_zero_averages_then_reports_height():
    z = BaroZero(zero_s=1.0)
    p0 = isa_pressure_hpa(250.0)
    for _ in range(99):
        assert math.isnan(z.add(p0, 0.01))
    z.add(p0, 0.01)
    assert z.done and z.ground_amsl_m == pytest.approx(250.0, abs=1e-3)
    assert z.add(isa_pressure_hpa(260.0), 0.01) == pytest.approx(10.0, abs=1e-3)
