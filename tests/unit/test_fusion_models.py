"""The sim's new models: baro drift, rangefinder, Dryden vertical wind, the GPS delay line, DISTANCE_SENSOR bytes."""

import math

import numpy as np
import pytest

from autopilot.wire.dialect import MAV
from autopilot.wire.simlink import distance_m, distance_payload
from sim_bridge.plant.baro import BaroConfig, Barometer
from sim_bridge.plant.gps import DelayLine
from sim_bridge.plant.rangefinder import Rangefinder, RangefinderConfig
from sim_bridge.plant.wind import DrydenWind, WindConfig

pytestmark = pytest.mark.unit


def test_baro_drift_is_a_rate_plus_a_walk_from_its_own_generator():
    plain = Barometer(np.random.default_rng(1), BaroConfig())
    drifting = Barometer(np.random.default_rng(1), BaroConfig(drift_mps=0.02, walk_m=0.5), np.random.default_rng(9))
    ends = []
    for _ in range(15000):
        a, b = plain.read(10.0, 0.01), drifting.read(10.0, 0.01)
        ends.append(b.alt_amsl_m - a.alt_amsl_m)  # the same noise draws: only the drift differs
    assert ends[-1] == pytest.approx(drifting.drift_m, abs=1e-9)
    assert 3.0 - 2.5 < drifting.drift_m < 3.0 + 2.5  # 150 s at 0.02 m/s, walk sigma 0.5 m per 100 s
    with pytest.raises(ValueError):
        Barometer(np.random.default_rng(1), BaroConfig(walk_m=0.1))


def test_random_walk_grows_as_configured():
    finals = []
    for seed in range(200):
        b = Barometer(np.random.default_rng(0), BaroConfig(noise_std_m=0.0, walk_m=0.5), np.random.default_rng(seed))
        for _ in range(100):
            b.read(0.0, 1.0)
        finals.append(b.drift_m)
    assert np.std(finals) == pytest.approx(0.5, rel=0.15)


def test_rangefinder_reads_inside_its_range_only():
    r = Rangefinder(np.random.default_rng(2), RangefinderConfig(noise_m=0.0))
    assert r.read(0.0) == pytest.approx(0.1)  # its mounting height when landed
    assert r.read(5.0) == pytest.approx(5.1)
    assert math.isnan(r.read(7.95))  # 8.05 m: beyond 8 m
    r.failed = True
    assert math.isnan(r.read(1.0))


def test_distance_sensor_payload_matches_pymavlink_and_marks_out_of_range():
    mav = MAV.MAVLink(None)
    ref = mav.distance_sensor_encode(1234, 5, 800, 512, MAV.MAV_DISTANCE_SENSOR_LASER, 0,
                                     MAV.MAV_SENSOR_ROTATION_PITCH_270, 4)  # fmt: skip
    ref.pack(mav)
    payload = distance_payload(1234, 5.12, 0.05, 8.0, 0.02)
    assert payload == bytes(ref.get_msgbuf()[10:-2]).ljust(len(payload), b"\0")
    fields = MAV.MAVLink_distance_sensor_message.unpacker.unpack(payload)
    assert distance_m(fields) == pytest.approx((5.12, 0.05, 8.0))
    out = MAV.MAVLink_distance_sensor_message.unpacker.unpack(distance_payload(0, math.nan, 0.05, 8.0, 0.02))
    assert out[3] == 801 and math.isnan(distance_m(out)[0])


def test_dryden_wind_has_its_sigma_and_correlation_time():
    cfg = WindConfig(sigma_mps=1.0, length_m=20.0, mean_mps=5.0)
    w = DrydenWind(np.random.default_rng(3), cfg, 0.01)
    x = np.array([w.step() for _ in range(300000)])
    assert np.std(x) == pytest.approx(1.0, rel=0.1)
    # The vertical Dryden autocorrelation: R(ξ)/σ² = (1 − ξ/2L)·exp(−ξ/L), ξ = V·lag (MIL-F-8785C).
    for frac in (0.5, 1.0):
        lag = int(frac * cfg.tau_s / 0.01)
        rho = np.corrcoef(x[:-lag], x[lag:])[0, 1]
        assert rho == pytest.approx((1.0 - frac / 2.0) * math.exp(-frac), abs=0.08)


def test_delay_line_releases_in_order_when_due():
    d = DelayLine()
    assert d.due_k == math.inf
    d.push(5, "a")
    d.push(25, "b")
    assert d.due_k == 5 and d.pop() == "a" and d.due_k == 25 and d.pop() == "b" and d.due_k == math.inf


def test_autopilot_param_option_is_checked_against_the_table():
    from autopilot.core.errors import ConfigError
    from autopilot.shell.cli import parse_params

    assert parse_params(["alt_src_gps=1", "ALT_GPS_DELAY=120"]) == {"ALT_SRC_GPS": 1.0, "ALT_GPS_DELAY": 120.0}
    for bad in (["ALT_SRC_GPS"], ["NO_SUCH=1"], ["ALT_SRC_GPS=7"]):
        with pytest.raises(ConfigError):
            parse_params(bad)
