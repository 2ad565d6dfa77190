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
from sim_bridge.plant.dynamics import PlantParams
from sim_bridge.plant.gps import GpsConfig
from sim_bridge.plant.rangefinder import RangefinderConfig
from sim_bridge.plant.wind import WindConfig

pytestmark = pytest.mark.closed_loop

# A receiver good enough to hold 0.5 m: 0.3 m sigma, errors correlated over 2 s. The sim's default (1.5 m over 30 s)
# bounds any fused estimate near its own 1.5 m (docs/sensors-failsafes.md, altitude sources).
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
    assert isinstance(loop.core.estimation.kf, AltitudeKF) and not isinstance(loop.core.estimation.kf, AltitudeKF3)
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
    i = int(np.argmax(alt <= 1e-3))  # touchdown: the first tick within a millimetre of the ground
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


def wind_hold(sigma_mps, seed=4, **params):
    """120 s of hold at 10 m in Dryden vertical wind: (truth's RMS distance from 10 m, the flight)."""
    loop = ClosedLoop(ParamSet(params), wind=WindConfig(sigma_mps=sigma_mps), seed=seed)
    hover(loop)
    k0 = loop.k
    loop.run_for(120.0)
    a = loop.trace.arrays()
    return float(np.sqrt(np.mean((a["alt"][k0:] - 10.0) ** 2))), loop


def wind_hold_rms(sigma_mps, seed=4, **params):
    return wind_hold(sigma_mps, seed, **params)[0]


@pytest.mark.parametrize("seed", [1, 4, 8])
def test_wind_hold_within_0p3_m_rms(seed):
    """Must-show 5: 1 m/s sigma Dryden vertical wind, hold at 10 m with the shipped parameters (the paper's gains
    and the disturbance observer, ALT_DOB_W 4). The paper's loop alone (ALT_DOB_EN 0) gives way to the same wind by
    more than twice as much."""
    shipped = wind_hold_rms(1.0, seed)
    paper_loop = wind_hold_rms(1.0, seed, ALT_DOB_EN=0)
    print(f"\nseed {seed}, wind 1 m/s sigma: hold {shipped:.3f} m RMS shipped, {paper_loop:.3f} m without the observer")
    assert shipped < 0.3
    assert paper_loop > 2.0 * shipped


def test_wind_moves_the_hold_and_0p3_m_s_sigma_holds_within_0p3_m():
    """The wind model reaches the vehicle: 0.3 m/s sigma moves the paper's loop by a few decimetres, and the
    observer takes most of it back."""
    paper_loop = wind_hold_rms(0.3, ALT_DOB_EN=0)
    shipped = wind_hold_rms(0.3)
    print(f"\nwind 0.3 m/s sigma: hold {paper_loop:.3f} m RMS without the observer, {shipped:.3f} m with it")
    assert 0.1 < paper_loop < 0.3
    assert 0.01 < shipped < paper_loop / 2.0


def test_the_observer_estimates_the_wind_it_cancels():
    """What the observer cancels is the wind's drag force (B/m)*w: averaged over 0.5 s (the estimate also carries
    about 0.12 m/s^2 of the barometer's noise, which the vehicle's inertia filters), it follows the true
    disturbance with the same spread, under a second late, with a correlation above 0.75 at the best lag."""
    _rms, loop = wind_hold(1.0, seed=2)
    d_true, d_est = [], []
    for _ in range(int(60.0 / loop.dt_s)):
        loop.tick()
        d_true.append(loop.plant.p.drag_nspm / loop.plant.p.mass_kg * loop.wind.w_mps)
        d_est.append(loop.core.estimation.dob.d_mps2)
    box = np.ones(int(0.5 / loop.dt_s)) / int(0.5 / loop.dt_s)
    d_true, d_est = np.convolve(d_true, box, "valid"), np.convolve(d_est, box, "valid")
    lags = range(0, int(2.0 / loop.dt_s), 5)
    corr = [float(np.corrcoef(d_true[: d_true.size - k], d_est[k:])[0, 1]) for k in lags]
    best = int(np.argmax(corr))
    lag_s = lags[best] * loop.dt_s
    print(f"\ndisturbance {np.std(d_true):.3f} m/s^2 sigma, estimate {np.std(d_est):.3f}: correlation {corr[best]:.3f}"
          f" {lag_s:.2f} s late")  # fmt: skip
    assert corr[best] > 0.75
    assert 0.2 <= lag_s <= 1.5
    assert 0.7 < np.std(d_est) / np.std(d_true) < 1.3


@pytest.mark.parametrize("mass_kg", [2.4, 2.6])
def test_a_wrong_mass_is_a_constant_disturbance_the_observer_removes(mass_kg):
    """The vehicle 4 % lighter or heavier than VEH_MASS says: the observer's estimate settles on the acceleration
    the model gets wrong, g*(1 - m/2.5) at rest (with the integrator's small share; averaged over 20 s, as the
    barometer's noise moves it by about 0.07 m/s^2), and the hold comes back to 10 m; the paper's loop
    stays about 2 m off: d/Kp less the integral (ALT_KI*ALT_IMAX = 0.025 m/s^2), and the D term pushing on the
    climb estimate, which the filter, blind to d, biases by about 1.2 s*d."""

    def fly(**params):
        """From 40 to 60 s after the takeoff command: the mean altitude error, the mean of the observer's estimate
        less the integral. (Without the observer the heavier vehicle never even ends its takeoff.)"""
        loop = ClosedLoop(ParamSet(params), plant_params=PlantParams(mass_kg=mass_kg), seed=3)
        loop.arm_and_takeoff(10.0)
        loop.run_for(40.0)
        err, cancel = [], []
        for _ in range(int(20.0 / loop.dt_s)):
            out = loop.tick()
            err.append(loop.plant.alt_m - 10.0)
            cancel.append((loop.core.estimation.dob.d_mps2 if loop.core.estimation.dob else 0.0) - out.terms.i_mps2)
        return float(np.mean(err)), float(np.mean(cancel))

    err, cancel = fly()
    d_true = 9.81 * (1.0 - mass_kg / 2.5)  # at rest the thrust is the true weight: d = g - T/m_model
    print(f"\nmass {mass_kg} kg: cancelled {cancel:+.4f} m/s^2 (the model's error {d_true:+.4f}), hold {err:+.4f} m")
    assert cancel == pytest.approx(d_true, rel=0.02)
    assert abs(err) < 0.01
    paper_err, _ = fly(ALT_DOB_EN=0)
    print(f"without the observer: hold {paper_err:+.3f} m")
    assert abs(paper_err) > 0.5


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
