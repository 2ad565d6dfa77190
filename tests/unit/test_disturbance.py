"""The disturbance observer on its own: pole placement, a constant disturbance found exactly on the plant, no
estimate from an exact model, the clamp, jumps and gaps in the barometer, bad configuration."""

import math

import numpy as np
import pytest

from autopilot.core import disturbance as dist
from autopilot.core.disturbance import DisturbanceObserver
from autopilot.core.errors import ConfigError
from autopilot.core.model import VehicleModel
from sim_bridge.plant.dynamics import VerticalPlant

pytestmark = pytest.mark.unit

M = VehicleModel()
DT = 0.01


@pytest.mark.parametrize("w", [1.0, 3.0, 8.0])
def test_the_error_poles_are_the_butterworth_pattern_of_radius_w(w):
    obs = DisturbanceObserver(M, w, 2.0)
    beta = M.drag_nspm / M.mass_kg
    a = np.array([[0.0, 1.0, 0.0], [0.0, -beta, 1.0], [0.0, 0.0, 0.0]])
    lc = np.outer(obs.gains, [1.0, 0.0, 0.0])
    poles = np.sort_complex(np.linalg.eigvals(a - lc))
    want = np.sort_complex(np.array([-w, w * np.exp(2j * np.pi / 3), w * np.exp(-2j * np.pi / 3)]))
    assert np.allclose(poles, want, atol=1e-9 * w)
    assert np.allclose(np.abs(poles), w)


def fly(force_n, thrust_n, seconds, w=4.0, limit=2.0, baro=lambda t, z: z):
    """The plant held at a constant thrust with a constant extra force; the observer reads its altitude."""
    plant = VerticalPlant(alt_m=50.0, disturbance=lambda _t: force_n)
    obs = DisturbanceObserver(M, w, limit)
    for k in range(int(seconds / DT)):
        obs.update(baro(k * DT, plant.alt_m), thrust_n, DT)
        plant.step(M.u_for_thrust(thrust_n), DT)
    return obs, plant


@pytest.mark.parametrize("force_n", [-1.0, 0.3, 1.5])
def test_a_constant_force_is_found_whatever_the_motion(force_n):
    """1.2 x the weight and a push: the vehicle accelerates away, yet the estimate settles on force/m."""
    obs, plant = fly(force_n, 1.2 * M.weight_n, 6.0)
    assert abs(plant.climb_mps) > 5.0  # it is moving fast, not holding
    assert obs.d_mps2 == pytest.approx(force_n / M.mass_kg, abs=2e-3)


def test_an_exact_model_gives_no_estimate():
    """Climbing at half a g for 5 s (15 m/s): what it reads is the discretisation of the drag, 0.05 % of that."""
    obs, plant = fly(0.0, 1.5 * M.weight_n, 5.0)
    assert plant.climb_mps > 10.0
    assert abs(obs.d_mps2) < 3e-3


def test_the_estimate_is_clamped():
    obs, _plant = fly(10.0, M.weight_n, 5.0, limit=1.0)  # 4 m/s^2 of push, 1 m/s^2 allowed
    assert obs.d_mps2 == 1.0


def test_a_step_in_the_barometer_is_not_an_acceleration():
    """A 2 m re-zero of the barometer mid-flight: the observer re-anchors and keeps its estimate."""
    obs, _ = fly(1.0, M.weight_n, 8.0, baro=lambda t, z: z + (2.0 if t > 5.0 else 0.0))
    assert obs.d_mps2 == pytest.approx(0.4, abs=2e-3)


def test_without_the_barometer_the_estimate_fades_and_comes_back():
    obs = DisturbanceObserver(M, 4.0, 2.0)
    plant = VerticalPlant(alt_m=50.0, disturbance=lambda _t: 1.0)
    seen = []
    for k in range(int(12.0 / DT)):
        gap = 4.0 <= k * DT < 7.0
        seen.append(obs.update(math.nan if gap else plant.alt_m, M.weight_n, DT))
        plant.step(M.u_hover, DT)
    assert seen[int(3.9 / DT)] == pytest.approx(0.4, abs=2e-3)
    assert seen[int(4.0 / DT) + int(dist.ANCHOR_S / DT) - 1] == pytest.approx(0.4, abs=2e-3)  # a short gap: held
    assert abs(seen[int(6.9 / DT)]) < 0.4 * math.exp(-2.5 / dist.FADE_S)  # then it fades
    assert seen[-1] == pytest.approx(0.4, abs=2e-3)  # and is learnt again after


def test_reset_forgets():
    obs, _ = fly(1.0, M.weight_n, 4.0)
    obs.reset()
    assert obs.d_mps2 == 0.0 and math.isnan(obs.alt_m)


@pytest.mark.parametrize("w, limit", [(0.0, 1.0), (-1.0, 1.0), (math.inf, 1.0), (4.0, -0.1), (4.0, math.nan)])
def test_bad_configuration_is_refused(w, limit):
    with pytest.raises(ConfigError):
        DisturbanceObserver(M, w, limit)


def stuck_flight(thrust_n, seconds=8.0):
    """The barometer freezes at 3 s; the worst estimate after that (the plant has no disturbance)."""
    plant = VerticalPlant(alt_m=50.0, climb_mps=0.0)
    obs = DisturbanceObserver(M, 3.0, 2.0)
    stuck_at = None
    worst = 0.0
    for k in range(int(seconds / DT)):
        if k * DT >= 3.0 and stuck_at is None:
            stuck_at = plant.alt_m
        d = obs.update(plant.alt_m if stuck_at is None else stuck_at, thrust_n, DT)
        if stuck_at is not None:
            worst = max(worst, abs(d))
        plant.step(M.u_for_thrust(thrust_n), DT)
    return worst, obs


def test_a_stuck_barometer_is_not_learnt_from(monkeypatch):
    """The barometer freezes while the vehicle drifts up at 1 % over its weight: a barometer that cannot move reads
    as a disturbance cancelling the thrust. After STALE_SAMPLES repeats the observer stops learning and fades."""
    worst, obs = stuck_flight(1.01 * M.weight_n)
    assert worst < 0.05 and abs(obs.d_mps2) < 1e-3
    monkeypatch.setattr(dist, "STALE_SAMPLES", 10**9)  # without the check
    worst, obs = stuck_flight(1.01 * M.weight_n)
    assert worst > 0.09 and obs.d_mps2 == pytest.approx(-0.0981, rel=0.05)  # it cancels the 0.01 g it commands


def test_it_fades_from_its_mean_not_from_a_moment_of_noise():
    rng = np.random.default_rng(1)
    plant = VerticalPlant(alt_m=50.0, disturbance=lambda _t: 0.5)
    obs = DisturbanceObserver(M, 3.0, 2.0)
    for _ in range(int(10.0 / DT)):
        obs.update(plant.alt_m + 0.1 * rng.standard_normal(), M.weight_n, DT)
        plant.step(M.u_hover, DT)
    spread = obs.d_mps2 - 0.2
    first = obs.hold(0.0)
    assert abs(obs.mean_mps2 - 0.2) < 0.03  # the mean is the push, 0.5 N / 2.5 kg
    assert abs(first - 0.2) < 0.03 and abs(first - 0.2) < max(abs(spread), 0.03)


@pytest.mark.parametrize("noise_m", [0.05, 0.3])
def test_a_noisy_barometer_is_not_a_string_of_steps(noise_m):
    """A 0.3 m-noise barometer puts one sample in ten beyond 0.5 m: the step test scales with the residuals' own
    RMS, so the observer keeps learning and finds the push (a fixed 0.5 m re-anchored on the noise)."""
    rng = np.random.default_rng(2)
    plant = VerticalPlant(alt_m=50.0, disturbance=lambda _t: 0.5)
    obs = DisturbanceObserver(M, 3.0, 2.0)
    seen = []
    for _ in range(int(40.0 / DT)):
        seen.append(obs.update(plant.alt_m + noise_m * rng.standard_normal(), M.weight_n, DT))
        plant.step(M.u_hover, DT)
    assert np.mean(seen[int(10.0 / DT) :]) == pytest.approx(0.2, abs=0.02)
