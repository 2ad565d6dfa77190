"""The failsafes part alone (autopilot.core.failsafes) and the sensor-health part (autopilot.core.health): what each
failsafe asks of the vehicle in each situation, and the bits it leaves."""

import math

import pytest

from autopilot.core.estimator import Estimate
from autopilot.core.events import Events
from autopilot.core.failsafes import DISARM, NONE, FailsafeAction, Failsafes
from autopilot.core.health import SensorHealth
from autopilot.core.params import ParamSet
from autopilot.core.records import BatteryReading, CoreInputs, Failsafe, FlightState, GpsFix, Mode

pytestmark = pytest.mark.unit

IN_AIR, ON_GROUND, LANDING = FlightState.IN_AIR, FlightState.ON_GROUND, FlightState.LANDING


def made() -> tuple[Failsafes, Events]:
    events = Events()
    return Failsafes(events), events


@pytest.mark.parametrize(
    ("action", "armed", "state", "expected", "text"),
    [
        (1, True, IN_AIR, FailsafeAction(Mode.RTL), "GCS lost: RTL"),
        (5, True, IN_AIR, FailsafeAction(Mode.LAND), "GCS lost: LAND"),
        (7, True, IN_AIR, FailsafeAction(Mode.BRAKE), "GCS lost: BRAKE"),
        (1, True, LANDING, NONE, "GCS lost: continuing landing"),
        (1, True, ON_GROUND, DISARM, "GCS lost: disarming"),
        (1, False, ON_GROUND, NONE, "GCS lost"),
    ],
)
def test_the_gcs_failsafe_asks_for_what_the_situation_needs(action, armed, state, expected, text):
    fs, events = made()
    assert fs.gcs_lost(action, armed, state) == expected
    assert [t for _s, t in events.drain()] == [text]
    assert fs.flags(False) == Failsafe.GCS
    assert fs.gcs_lost(action, armed, state) is NONE and not events.drain()  # once until regained
    fs.gcs_regained()
    assert fs.flags(False) == Failsafe.NONE and [t for _s, t in events.drain()] == ["GCS regained"]


def test_the_gcs_failsafe_off_does_nothing():
    fs, events = made()
    assert fs.gcs_lost(0, True, IN_AIR) is NONE and fs.bits == 0 and not events.drain()


@pytest.mark.parametrize(
    ("action", "armed", "state", "expected"),
    [
        (0, True, IN_AIR, NONE),
        (1, True, IN_AIR, FailsafeAction(Mode.LAND)),
        (2, True, IN_AIR, FailsafeAction(Mode.RTL)),
        (2, True, ON_GROUND, DISARM),
        (0, True, ON_GROUND, NONE),
        (2, False, ON_GROUND, NONE),
    ],
)
def test_the_battery_failsafe_acts_as_batt_fs_low_act_says(action, armed, state, expected):
    fs, events = made()
    assert fs.battery_low("14.0 V, 4500 mAh used", action, armed, state) == expected
    ((_s, text),) = events.drain()
    assert text.startswith("Battery low: 14.0 V") and fs.prearm_failures() == ["battery low"]


def test_the_baro_failsafe_lands_unless_landing_and_keeps_its_altitude_while_lost():
    fs, events = made()
    assert math.isnan(fs.dead_reckoning_alt_m)
    assert fs.baro_lost(Estimate(12.0, 0.0, 0.1, 0.1, True), IN_AIR) is True
    assert fs.dead_reckoning_alt_m == 12.0 and fs.flags(True) == Failsafe.BARO | Failsafe.EKF
    assert [t for _s, t in events.drain()] == ["Baro lost: dead-reckoning descent"]
    fs.baro_recovered()
    assert math.isnan(fs.dead_reckoning_alt_m) and fs.flags(False) == Failsafe.NONE
    assert fs.baro_lost(Estimate(-1.0, 0.0, 0.1, 0.1, True), LANDING) is False
    assert fs.dead_reckoning_alt_m == 0.0  # never below the ground


def test_sensor_health_reports_the_fix_the_timeout_and_a_low_battery_once():
    events = Events()
    params = ParamSet({"ARMING_GPS": 1.0, "BATT_LOW_MAH": 1000.0, "BATT_CAPACITY": 5000.0})
    health = SensorHealth(events, params)
    assert health.prearm_failures() == ["GPS: need 3D fix"]
    fix = GpsFix(1.0, 3, 0, 0, 100.0, 100, 100, 10)
    assert health.reports(CoreInputs(1.0, gps=fix), armed=False) is None
    assert (health.gps_fix_type, health.gps_healthy, health.gps_last) == (3, True, fix)
    assert health.prearm_failures() == [] and [t for _s, t in events.drain()] == ["GPS: 3D fix, 10 satellites"]
    assert health.reports(CoreInputs(health.gps_deadline_s + 0.01), armed=False) is None
    assert health.gps_fix_type == 0 and "GPS lost" in events.drain()[0][1]
    low = BatteryReading(15.0, 10.0, 4200.0, 4)
    assert health.reports(CoreInputs(6.0, battery=low), armed=True) == "15.0 V, 4200 mAh used"
    assert health.reports(CoreInputs(6.1, battery=low), armed=True) is None  # low once
    assert health.battery_state is not None and health.battery_state.remaining_pct == pytest.approx(16.0)
