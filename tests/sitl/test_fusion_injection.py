"""Issue 15 in SITL: MAV_CMD_INJECT_FAILURE on each sensor and type, refused with SIM_FAIL_EN 0; the fused vehicle
detects or tolerates each failure as the table of docs/sensors-failsafes.md says, keeps flying, and lands at the
end.

One vehicle per sensor runs through the eight types in turn (inject, watch, clear), to keep the suite short."""

import math

import pytest

from gcs_scripts.errors import CommandError

from .test_failsafes import FAULT_SPEED, climb_to
from .test_gcs_tools import gcs, url

pytestmark = pytest.mark.sitl

INJECT = 420  # MAV_CMD_INJECT_FAILURE
BARO, GPS, RNG = 3, 4, 7  # FAILURE_UNIT_SENSOR_*
OK, OFF, STUCK, GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT = range(8)
GOOD_GPS = ["--gps-noise-m", "0.3", "--gps-tau-s", "2"]
WATCH_S = 7.0  # long enough for a gate failure to drop a source (3 s of failures, less the passes)


class Watch:
    """The truth's worst distance from a target altitude, and the STATUSTEXTs, since the last ``reset``."""

    def __init__(self, c, target_m):
        self.c, self.target_m = c, target_m
        self.worst_m = 0.0
        self.est_flags = []
        c.listeners.append(self._on)
        self.reset()

    def _on(self, m):
        t = m.get_type()
        if t == "SIM_STATE":
            self.worst_m = max(self.worst_m, abs(m.alt - self.target_m))
        elif t == "ESTIMATOR_STATUS":
            self.est_flags.append(m.flags)

    def reset(self):
        self.worst_m = 0.0
        self.est_flags = []
        self.n_texts = len(self.c.state.texts)

    def texts(self):
        return self.c.state.texts[self.n_texts :]

    def run(self, unit, kind, seconds=WATCH_S):
        self.reset()
        self.c.command(INJECT, unit, kind, 0)
        t0 = self.c.state.time_s
        self.c.wait(lambda s: s.time_s >= t0 + seconds, vehicle_s=seconds + 2.0, what=f"{seconds} s of failure")
        seen = (self.worst_m, self.texts(), list(self.est_flags))
        print(f"\nunit {unit} type {kind}: truth within {self.worst_m:.2f} m of the target; {seen[1]}")
        self.c.command(INJECT, unit, OK, 0)
        t1 = self.c.state.time_s
        self.c.wait(lambda s: s.time_s >= t1 + 3.0, vehicle_s=5.0, what="recovery")
        return seen


def fused_vehicle(sitl_factory, alt_m, cli=False, **params):
    v = sitl_factory(speed=FAULT_SPEED, sim_args=GOOD_GPS)
    c = v.client
    if cli:  # vtol-gcs inject: refused (exit 1, the vehicle's reason), then accepted once SIM_FAIL_EN is 1
        code, obj, _err, _s = gcs("inject", "rangefinder", "off", "--url", url(v))
        assert code == 1 and "SIM_FAIL_EN 0" in obj["error"], obj
    with pytest.raises(CommandError) as refused:
        c.command(INJECT, BARO, OFF, 0)  # SIM_FAIL_EN is 0 by default
    assert refused.value.result == 2 and "SIM_FAIL_EN 0" in refused.value.reason  # MAV_RESULT_DENIED
    with pytest.raises(CommandError) as unsupported:
        c.command(INJECT, 5, OFF, 0)  # FAILURE_UNIT_SENSOR_AIRSPEED: we have none
    assert unsupported.value.result == 3  # MAV_RESULT_UNSUPPORTED
    for name, value in {"SIM_FAIL_EN": 1, "ALT_GPS_NOISE": 0.3, **params}.items():
        c.param_set(name, value)
    if cli:
        code, obj, _err, _s = gcs("inject", "rangefinder", "ok", "--url", url(v))
        assert code == 0 and obj["failure_unit"] == RNG and obj["failure_type"] == OK, obj
    climb_to(c, alt_m)
    return v, c, Watch(c, alt_m)


def land_softly(v, c):
    c.land()
    c.wait(lambda s: not s.armed, vehicle_s=60.0, what="landed and disarmed")
    assert c.state.true_alt_m < 0.05


def test_baro_failures_with_gps_fused(sitl_factory):
    v, c, w = fused_vehicle(sitl_factory, 10.0, ALT_SRC_GPS=1)
    for kind in (STUCK, GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT, OFF):
        worst, texts, _flags = w.run(BARO, kind)
        assert c.state.armed and c.state.mode == "GUIDED", (kind, texts)
        assert worst < 1.0, (kind, worst, texts)  # held on GPS altitude
        assert not any("Baro lost" in t for t in texts), (kind, texts)  # no dead-reckoning: GPS holds it
        if kind in (GARBAGE, WRONG):
            assert any(t.startswith("Failure injected: baro") for t in texts)
    land_softly(v, c)


def through_the_types(c, w, unit, name):
    """Each type but OK on one source: the vehicle keeps flying within 1 m; OFF is a timeout, GARBAGE and WRONG a
    gate failure, each with its STATUSTEXT. Yields (type, ESTIMATOR_STATUS flags, STATUSTEXTs) for the caller's
    checks."""
    for kind in (OFF, STUCK, GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT):
        worst, texts, flags = w.run(unit, kind)
        assert c.state.armed and worst < 1.0, (kind, worst, texts)
        if kind == OFF:
            assert f"EKF: {name} lost: no data for 1 s" in texts
        if kind in (GARBAGE, WRONG):
            assert f"EKF: {name} dropped: innovations fail gate" in texts, (kind, texts)
        yield kind, flags, texts


def test_gps_failures(sitl_factory):
    v, c, w = fused_vehicle(sitl_factory, 10.0, ALT_SRC_GPS=1)
    for kind, flags, _texts in through_the_types(c, w, GPS, "GPS alt"):
        if kind in (GARBAGE, WRONG):
            assert any(f & 1024 for f in flags)  # ESTIMATOR_GPS_GLITCH
    land_softly(v, c)


def test_rangefinder_failures(sitl_factory):
    v, c, w = fused_vehicle(sitl_factory, 5.0, cli=True, ALT_SRC_RNG=1)
    distances = []
    c.listeners.append(lambda m: distances.append(m.current_distance) if m.get_type() == "DISTANCE_SENSOR" else None)
    c.wait(lambda s: bool(distances), vehicle_s=2.0, what="DISTANCE_SENSOR")
    assert abs(distances[-1] - 510) < 15  # 5 m plus its 0.1 m ground clearance, in cm
    for kind, flags, texts in through_the_types(c, w, RNG, "rangefinder"):
        if kind in (STUCK, GARBAGE, WRONG):
            assert not flags[-1] & 64  # ESTIMATOR_POS_VERT_AGL off while dropped
        if kind == STUCK:  # its frozen distance (in whole cm on the wire) repeats: dropped, not flown on
            assert "EKF: rangefinder stuck: the same reading for 1 s" in texts, texts
        if kind == GARBAGE:  # dropped for the garbage, not (as it was) the healthy one after the stuck readings
            injected = texts.index("Failure injected: rangefinder garbage")
            assert texts.index("EKF: rangefinder dropped: innovations fail gate") > injected, texts
    assert not math.isnan(c.state.true_alt_m)
    land_softly(v, c)


def test_sim_drift_wind_and_gps_latency_options_fly(sitl_factory):
    """The sim's new options over the real link: a drifting barometer (1.5 m in 30 s), turbulence and a 200 ms GPS
    latency; with GPS altitude fused (ALT_GPS_DELAY 200) the vehicle holds the true altitude."""
    v = sitl_factory(speed=FAULT_SPEED, sim_args=GOOD_GPS + ["--baro-drift-mps", "0.05", "--wind-sigma-mps", "0.3",
                                                             "--gps-delay-ms", "200"])  # fmt: skip
    c = v.client
    for name, value in (("ALT_SRC_GPS", 1), ("ALT_GPS_NOISE", 0.3), ("ALT_GPS_DELAY", 200)):
        c.param_set(name, value)
    c.wait(lambda s: "EKF: GPS alt origin set, fusing" in s.texts, vehicle_s=15.0, what="GPS origin")
    climb_to(c, 8.0)
    w = Watch(c, 8.0)
    press = []
    c.listeners.append(lambda m: press.append(m.press_abs) if m.get_type() == "SCALED_PRESSURE" else None)
    t0 = c.state.time_s
    c.wait(lambda s: s.time_s >= t0 + 30.0, vehicle_s=32.0, what="30 s of hold")
    assert w.worst_m < 1.0 and c.state.armed
    # hPa to metres near sea level: over the 30 s the barometer rose 1.5 m (the means of 2 s at each end, 4 Hz)
    drift_m = (sum(press[:8]) - sum(press[-8:])) / 8 / 0.1201
    assert 1.0 < drift_m < 2.2, drift_m
    assert abs(c.state.alt_m - 8.0) < 0.5  # the estimate stays on the target, not on the drifting barometer
