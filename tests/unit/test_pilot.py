"""The pilot's throttle stick alone (autopilot.core.pilot) and its failsafe (autopilot.core.failsafes), on made-up
sticks: ArduCopter's get_pilot_desired_climb_rate written out with its default parameters, the arm check, the radio
failsafe's actions by mode."""

import io
import json
import math
import sys

import pytest

from autopilot.core.events import Events
from autopilot.core.failsafes import Failsafes
from autopilot.core.params import ParamSet
from autopilot.core.pilot import PilotStick, desired_climb_rate_cms
from autopilot.core.records import FS_RADIO, FlightState, Mode
from autopilot.core.reference import ReferenceGenerator
from gcs_scripts import cli

pytestmark = pytest.mark.unit


@pytest.mark.parametrize(
    "stick, rate_cms",
    [
        (500, 0.0),  # mid stick
        (600, 0.0),  # the top of THR_DZ 100
        (400, 0.0),  # its bottom
        (1000, 250.0),  # full up: PILOT_SPEED_UP
        (0, -250.0),  # full down: PILOT_SPEED_DN 0 means PILOT_SPEED_UP
        (800, 125.0),  # half way from the dead zone's top to full: half of 250
        (200, -125.0),
        (1200, 250.0),  # clamped to 0 ... 1000 as ArduCopter's constrain_float
        (-50, -250.0),
    ],
)
def test_the_climb_rate_is_arducopters_with_its_defaults(stick, rate_cms):
    assert desired_climb_rate_cms(stick, ParamSet()) == pytest.approx(rate_cms)


def test_speed_dn_dead_zone_and_speed_up_are_read_from_the_table():
    p = ParamSet({"PILOT_SPEED_DN": 100, "PILOT_SPEED_UP": 400, "THR_DZ": 0})
    assert desired_climb_rate_cms(0, p) == pytest.approx(-100.0)
    assert desired_climb_rate_cms(1000, p) == pytest.approx(400.0)
    assert desired_climb_rate_cms(501, p) > 0.0 > desired_climb_rate_cms(499, p)


def test_no_stick_or_a_released_one_asks_for_nothing():
    pilot, p = PilotStick(), ParamSet()
    assert pilot.climb_rate_mps(p) == 0.0 and not pilot.too_high(p)
    pilot.hear(1000, 3.0)
    assert pilot.climb_rate_mps(p) == pytest.approx(2.5) and pilot.too_high(p) and pilot.heard_s == 3.0
    pilot.hear(None, 4.0)
    assert pilot.climb_rate_mps(p) == 0.0 and not pilot.too_high(p) and math.isnan(pilot.stick)
    pilot.hear(550, 5.0)  # in the dead zone: armable
    assert not pilot.too_high(p)


IN_AIR, ON_GROUND, LANDING = FlightState.IN_AIR, FlightState.ON_GROUND, FlightState.LANDING


@pytest.mark.parametrize(
    "action, mode, state, expect_mode, expect_disarm",
    [
        (1, Mode.ALT_HOLD, IN_AIR, Mode.RTL, False),
        (3, Mode.LOITER, IN_AIR, Mode.LAND, False),
        (7, Mode.ALT_HOLD, IN_AIR, Mode.BRAKE, False),
        (5, Mode.BRAKE, IN_AIR, Mode.LAND, False),
        (1, Mode.GUIDED, IN_AIR, None, False),  # needs no stick: goes on
        (1, Mode.AUTO, IN_AIR, None, False),
        (1, Mode.RTL, IN_AIR, None, False),
        (1, Mode.ALT_HOLD, LANDING, None, False),  # a landing goes on
        (1, Mode.ALT_HOLD, ON_GROUND, None, True),  # armed on the ground: disarm
        (0, Mode.ALT_HOLD, IN_AIR, None, False),  # off
    ],
)
def test_the_radio_failsafe_acts_only_where_the_stick_flies(action, mode, state, expect_mode, expect_disarm):
    fs = Failsafes(Events())
    act = fs.radio_lost(action, True, state, mode)
    assert (act.mode, act.disarm) == (expect_mode, expect_disarm)
    assert bool(fs.bits & FS_RADIO) == (action != 0)


def test_the_radio_failsafe_reports_once_and_clears_when_a_stick_returns():
    events = Events()
    fs = Failsafes(events)
    assert fs.radio_lost(1, True, IN_AIR, Mode.LOITER).mode == Mode.RTL
    assert fs.radio_lost(1, True, IN_AIR, Mode.LOITER).mode is None  # already active
    fs.radio_regained()
    fs.radio_regained()
    texts = [text for _, text in events.drain()]
    assert texts == ["Radio Failsafe: RTL", "Radio Failsafe Cleared"]
    assert not fs.bits & FS_RADIO


def test_the_reference_flies_a_climb_rate_within_the_acceleration_and_holds_where_it_stops():
    ref = ReferenceGenerator()
    ref.reset(10.0)
    dt = 0.01
    climbs = [ref.update_rate(2.0, 2.5, dt).climb_mps for _ in range(200)]
    assert max(b - a for a, b in zip(climbs, climbs[1:])) <= 2.5 * dt + 1e-12  # PILOT_ACCEL_Z
    assert climbs[79] == pytest.approx(2.0) and climbs[-1] == pytest.approx(2.0)  # reached after 0.8 s
    for _ in range(100):
        ref.update_rate(0.0, 2.5, dt)
    assert ref.climb_mps == pytest.approx(0.0, abs=1e-9) and ref.target_alt_m == ref.alt_m
    stopped_at = ref.alt_m
    for _ in range(100):  # the path then holds with the ordinary law: the target followed it
        ref.update(dt)
    assert ref.alt_m == pytest.approx(stopped_at, abs=1e-6)


def test_vtol_gcs_stick_without_a_terminal_asks_for_throttle(capsys, monkeypatch):
    monkeypatch.setattr(sys, "stdin", io.StringIO())  # not a terminal
    code = cli.main(["stick", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 2 and not out["ok"] and "--throttle" in out["error"]
