"""GPS / rangefinder fusion flown in process (ClosedLoop with the sim's drift, GPS, rangefinder and wind models):
the issue's must-shows 1, 2 and 5, the GPS delay, the seeded models, and the paper's filter with both sources off."""

import numpy as np
import pytest

from autopilot.core.estimator import AltitudeKF
from autopilot.core.flight import FlightState, Mode
from autopilot.core.fusion import AltitudeKF3
from autopilot.core.params import ParamSet
from sim_bridge.batch.closed_loop import ClosedLoop
from sim_bridge.plant.baro import BaroConfig
from sim_bridge.plant.gps import GpsConfig
from sim_bridge.plant.rangefinder import RangefinderConfig
from sim_bridge.plant.wind import WindConfig

pytestmark = pytest.mark.closed_loop

# A receiver good enough to hold 0.5 m: 0.3 m sigma, errors correlated over 2 s. The sim's default (1.5 m over 30 s)
# bounds any fused estimate near its own 1.5 m (README, Altitude sources).
GOOD_GPS = GpsConfig(noise_m=0.3, tau_s=2.0)
GROUND_S = 30.0  # GPS warm-up on the ground before the drift experiment's takeoff


def hover(loop, alt_m=10.0, ground_s=0.0):
    loop.run_for(ground_s)  # on the ground first: the GPS origin averages the fixes meanwhile
    loop.arm_and_takeoff(alt_m)
    assert loop.run_until(lambda o: o.state == FlightState.IN_AIR, 30.0)
    loop.run_for(5.0)


def drift_hold(gps_on, seed=1):
    params = ParamSet({"ALT_SRC_GPS": gps_on, "ALT_GPS_NOISE": GOOD_GPS.noise_m})
    loop = ClosedLoop(params, baro=BaroConfig(drift_mps=0.02), gps=GOOD_GPS, seed=seed)
    hover(loop, ground_s=GROUND_S)
    k0 = loop.k
    loop.run_for(150.0)
    a = loop.trace.arrays()
    return loop, a["est_alt"][k0:] - a["alt"][k0:], a["est_bias"][k0:] - a["baro_drift"][k0:]


def test_drift_baro_only_walks_away_and_gps_fusion_holds_it():
    """Must-show 1: 0.02 m/s of baro drift over 150 s of hold at 10 m."""
    loop, err, _ = drift_hold(gps_on=0)
    assert isinstance(loop.core.kf, AltitudeKF) and not isinstance(loop.core.kf, AltitudeKF3)
    assert np.mean(err[-100:]) > 2.5  # the estimate follows the drifting barometer
    assert abs(loop.plant.alt_m - 10.0) > 2.5  # and so does the vehicle
    loop, err, bias_err = drift_hold(gps_on=1)
    rms = float(np.sqrt(np.mean(err**2)))
    bias_rms = float(np.sqrt(np.mean(bias_err**2)))
    print(f"\nfused: alt error {rms:.3f} m RMS, bias error {bias_rms:.3f} m RMS, max {np.max(np.abs(bias_err)):.3f}")
    assert rms < 0.5
    assert bias_rms < 0.3
    assert loop.last.fusion.gps.healthy and loop.last.fusion.gps.rejected == 0
    assert any("GPS alt origin set" in t for _s, t in loop.core.events)


def test_gps_delay_is_fused_against_the_state_history():
    """A 300 ms receiver latency during 2.5 m/s climbs and descents: with ALT_GPS_DELAY set, the GPS innovations
    are centred; without it they lag the motion by climb rate x latency."""
    means = {}
    for delay_param in (0, 300):
        params = ParamSet({"ALT_SRC_GPS": 1, "ALT_GPS_NOISE": 0.3, "ALT_GPS_DELAY": delay_param})
        gps = GpsConfig(noise_m=0.05, tau_s=2.0, delay_ms=300.0)
        loop = ClosedLoop(params, gps=gps, seed=2)
        loop.run_for(6.0)  # the GPS origin: ORIGIN_FIXES on the ground
        loop.arm_and_takeoff(20.0)
        innov = []
        for _ in range(int(6.0 / loop.dt_s)):  # the climb
            out = loop.tick()
            st = out.fusion
            if st is not None and out.gps is not None and out.estimate.climb_mps > 2.0:
                innov.append(st.gps.innovation_m)
        means[delay_param] = float(np.mean(innov))
    print(f"\nGPS innovation while climbing: {means[0]:+.3f} m without, {means[300]:+.3f} m with the delay")
    assert means[0] < -0.25  # the late fix reads below the vehicle (2.5 m/s x 0.3 s, less what the filter follows)
    assert abs(means[300]) < 0.1


def rng_landing(seed, rng_on=1):
    params = ParamSet({"ALT_SRC_RNG": rng_on, "LAND_SPEED": 50})
    loop = ClosedLoop(params, baro=BaroConfig(drift_mps=1.0 / 60.0), rangefinder=RangefinderConfig(), seed=seed)
    hover(loop)
    loop.run_for(55.0)  # the barometer has drifted by 1 m
    assert abs(loop.last.estimate.alt_m - loop.plant.alt_m - 1.0) < 0.2
    k0 = loop.k
    loop.core.set_mode(Mode.LAND)
    landed = loop.run_until(lambda o: not o.armed, 40.0)
    a = loop.trace.arrays()
    alt, climb = a["alt"][k0:], a["climb"][k0:]
    i = int(np.argmax(alt <= 0.0))
    return loop, landed, float(-climb[i - 1]), (len(alt) - i) * loop.dt_s


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_rangefinder_landing_with_a_1_m_baro_bias_touches_down_slowly(seed):
    """Must-show 2: the height resets once when the rangefinder comes into range (by the bias), the flare lands at
    <= 0.3 m/s with LAND_SPEED 50 cm/s, and the land detector ends it promptly after touchdown."""
    loop, landed, touchdown_mps, on_ground_s = rng_landing(seed)
    resets = [t for _s, t in loop.core.events if "height reset" in t]
    print(f"\nseed {seed}: touchdown {touchdown_mps:.3f} m/s, disarmed {on_ground_s:.2f} s later; {resets}")
    assert landed
    assert touchdown_mps <= 0.3
    assert on_ground_s < 3.0
    steps = [float(t.split("reset ")[1].split(" m")[0]) for t in resets]
    assert len(steps) == 1 and -1.2 < steps[0] < -0.8


def test_baro_only_landing_with_the_same_bias_is_late():
    """The same flight without the rangefinder: touchdown at LAND_SPEED, and the biased estimate (still a metre up
    when the vehicle is down) keeps the land detector from ending the landing for a long while."""
    _loop, landed, touchdown_mps, _on_ground_s = rng_landing(1, rng_on=0)
    assert touchdown_mps > 0.45
    assert not landed


def wind_hold_rms(sigma_mps, seed=4):
    loop = ClosedLoop(ParamSet(), wind=WindConfig(sigma_mps=sigma_mps), seed=seed)
    hover(loop)
    k0 = loop.k
    loop.run_for(120.0)
    a = loop.trace.arrays()
    return float(np.sqrt(np.mean((a["alt"][k0:] - 10.0) ** 2)))


def test_wind_moves_the_hold_and_0p3_m_s_sigma_holds_within_0p3_m():
    rms = wind_hold_rms(0.3)
    print(f"\nwind 0.3 m/s sigma: hold error {rms:.3f} m RMS")
    assert 0.05 < rms < 0.3


@pytest.mark.xfail(strict=True, reason="shipped (paper-profile) gains hold 1 m/s sigma to about 0.7 m RMS")
def test_wind_hold_within_0p3_m_rms():
    """Must-show 5: 1 m/s sigma Dryden vertical wind, hold at 10 m with the shipped gains. Not met: the paper
    profile's soft gains (ALT_KP 0.5) give 0.66-0.79 m RMS over four seeds; gains stiff enough (KP 3, KI 1, KD 3:
    0.25-0.29 m) break the paper's step profile (peak climb 6.8 m/s). Strict: it fails loudly once it holds."""
    assert wind_hold_rms(1.0) < 0.3


def test_sensors_and_sources_off_leave_a_seeded_flight_as_it_was():
    """A baro-only flight is the same, tick for tick, with a GPS and a rangefinder present (not fused) and with a
    zero drift: every model draws from a generator of its own."""

    def fly(**kw):
        loop = ClosedLoop(ParamSet(), seed=5, **kw)
        hover(loop, 5.0)
        return loop.trace.arrays()

    plain = fly()
    more = fly(gps=GpsConfig(delay_ms=200.0), rangefinder=RangefinderConfig(), baro=BaroConfig(walk_m=0.0))
    for key in ("alt", "climb", "est_alt", "u"):
        assert np.array_equal(plain[key], more[key]), key
