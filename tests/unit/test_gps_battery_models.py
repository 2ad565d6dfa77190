"""The sim's GPS receiver and battery models (sim_bridge.plant.gps, sim_bridge.plant.battery)."""

import math

import numpy as np
import pytest

from autopilot.wire.instance import HOME_LAT_E7, HOME_LON_E7
from sim_bridge.plant.battery import OCV_CELL_V, Battery, BatteryConfig, ocv_cell_v
from sim_bridge.plant.gps import UERE_M, GpsConfig, GpsReceiver

pytestmark = pytest.mark.unit

FIX_DT_S = 0.2  # 5 Hz
HOVER_N = 2.5 * 9.81


def altitude_errors(n, seed=3, config=None):
    rx = GpsReceiver(np.random.default_rng(seed), config or GpsConfig())
    return np.array([rx.read(100.0, FIX_DT_S).alt_mm / 1000.0 - 100.0 for _ in range(n)])


def test_gps_error_has_the_stated_sigma_and_no_bias():
    # 200 000 fixes over 11 h: about 670 correlation times, so the sample sigma is good to a few percent.
    e = altitude_errors(200_000)
    assert np.std(e) == pytest.approx(1.5, rel=0.1)
    assert abs(np.mean(e)) < 0.3


def test_gps_error_is_first_order_gauss_markov_with_the_stated_time_constant():
    e = altitude_errors(200_000, seed=5)
    e = e - e.mean()

    def autocorr(lag):
        return float(np.dot(e[:-lag], e[lag:]) / np.dot(e, e))

    tau_fixes = int(30.0 / FIX_DT_S)
    assert autocorr(1) == pytest.approx(math.exp(-FIX_DT_S / 30.0), abs=0.01)  # consecutive fixes: correlated
    assert autocorr(tau_fixes) == pytest.approx(math.exp(-1.0), abs=0.12)
    assert abs(autocorr(10 * tau_fixes)) < 0.15  # far apart: independent
    # Differences between consecutive fixes are much smaller than the error itself (not white noise).
    assert np.std(np.diff(e)) < 0.2 * np.std(e)


def test_gps_fix_fields():
    rx = GpsReceiver(np.random.default_rng(1))
    fix = rx.read(488.0, FIX_DT_S)
    assert (fix.fix_type, fix.lat_e7, fix.lon_e7, fix.satellites) == (3, HOME_LAT_E7, HOME_LON_E7, 10)
    # epv = VDOP × 100 with sigma_v = VDOP × UERE: 1.5 m over 1.25 m is a VDOP of 1.2.
    assert fix.epv == 120 and fix.epv / 100.0 * UERE_M == pytest.approx(1.5)
    assert 0 < fix.eph < fix.epv
    assert abs(fix.alt_mm / 1000.0 - 488.0) < 8.0
    assert GpsConfig(noise_m=3.0).epv == 240


def test_gps_faults_and_the_draws_they_leave_alone():
    ref = GpsReceiver(np.random.default_rng(9))
    rx = GpsReceiver(np.random.default_rng(9))
    fixes = []
    for k in range(30):
        rx.failed = 10 <= k < 20
        rx.silent = 15 <= k < 20
        fixes.append((rx.read(50.0, FIX_DT_S), ref.read(50.0, FIX_DT_S)))
    for k, (got, want) in enumerate(fixes):
        if k < 10 or k >= 20:
            assert got == want  # the error process ran through the fault: the same fixes after it
        elif k < 15:
            assert (got.fix_type, got.satellites, got.eph, got.epv) == (1, 0, 65535, 65535)
        else:
            assert got is None


@pytest.mark.parametrize("bad", [dict(noise_m=-1.0), dict(tau_s=0.0), dict(rate_hz=0.0), dict(satellites=300)])
def test_gps_config_is_checked(bad):
    with pytest.raises(ValueError):
        GpsConfig(**bad)


def test_ocv_curve():
    assert ocv_cell_v(1.0) == 4.2 and ocv_cell_v(0.0) == 3.3
    assert ocv_cell_v(1.5) == 4.2 and ocv_cell_v(-0.1) == 3.3  # clamped
    soc = np.linspace(0.0, 1.0, 1001)
    v = np.array([ocv_cell_v(s) for s in soc])
    assert np.all(np.diff(v) > 0)  # rises with the charge
    assert ocv_cell_v(0.5) == pytest.approx((3.80 + 3.87) / 2)  # linear between the table's points
    assert OCV_CELL_V[0] == 3.30 and OCV_CELL_V[-1] == 4.20


def test_hover_current_is_what_a_2_5_kg_quad_draws():
    """Momentum theory with the defaults: 266 W at hover, 16-19.5 A over the pack's range at 4S."""
    c = BatteryConfig()
    assert c.electrical_power_w(HOVER_N) == pytest.approx(266.1, abs=0.5)
    b = Battery(c)
    currents = []
    while b.soc > 0.05:
        for _ in range(100):
            b.step(HOVER_N, 0.1)
        s = b.read()
        currents.append(s.current_a)
        assert s.voltage_v * s.current_a == pytest.approx(c.electrical_power_w(HOVER_N), rel=0.01)  # P = V·I
    assert 15.0 < min(currents) < max(currents) < 20.0
    # 4S 5000 mAh at hover: 15-17 minutes to 5 % (what such quads fly).
    assert 15 * 60 < len(currents) * 10.0 < 17 * 60


def test_consumed_charge_is_the_integral_of_the_current():
    b = Battery(BatteryConfig(capacity_mah=500.0))
    charge_as = 0.0
    for k in range(6000):  # 60 s at 100 Hz, the thrust varying
        thrust = HOVER_N * (1.0 + 0.5 * math.sin(k / 50.0))
        b.step(thrust, 0.01)
        charge_as += b.current_a * 0.01
        if k % 10 == 9:
            b.read()
    assert b.consumed_mah == pytest.approx(charge_as / 3.6, rel=1e-12)
    assert b.read().soc == pytest.approx(1.0 - b.consumed_mah / 500.0)
    assert 200.0 < b.consumed_mah < 400.0  # about 18 A for a minute


def test_motors_off_draw_only_the_avionics():
    b = Battery()
    b.step(0.0, 0.01)
    s = b.read()
    assert s.current_a == pytest.approx(5.0 / s.voltage_v, rel=1e-3)
    assert s.voltage_v == pytest.approx(16.8, abs=0.01)


@pytest.mark.parametrize(
    "bad", [dict(capacity_mah=0.0), dict(cells=0), dict(efficiency=1.5), dict(rotor_area_m2=0.0), dict(avionics_w=-1)]
)
def test_battery_config_is_checked(bad):
    with pytest.raises(ValueError):
        BatteryConfig(**bad)
