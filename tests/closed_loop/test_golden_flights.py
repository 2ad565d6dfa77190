"""The seeded closed-loop flights of :mod:`tests.closed_loop.golden` hash as recorded: a structural change of the
flight core keeps every tick's outputs, events, reached items and command results bit for bit (observer on and
off, fused sensors, every mode, a mission, the failsafes, the refusals)."""

import json

import pytest

from tests.closed_loop.golden import GOLDEN, SCENARIOS, fly

pytestmark = pytest.mark.closed_loop

RECORDED = json.loads(GOLDEN.read_text())


def test_every_scenario_has_a_recorded_digest():
    assert sorted(RECORDED) == sorted(sc.name for sc in SCENARIOS)


@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda sc: sc.name)
def test_the_seeded_flight_hashes_as_recorded(scenario):
    assert fly(scenario) == RECORDED[scenario.name], (
        f"{scenario.name}: the flight differs from the recorded one (python -m tests.closed_loop.golden)"
    )
