"""Every parameter's range flies (issue 14, must-show 6): both ends of each range the takeoff-hold-land flight
exercises meet the demo's criteria in the ranges study's conditions; the ends the table had before did not
(ALT_KP = 0, ALT_KD = 0); PARAM_SET refuses values outside the ranges, and subnormal REAL32s, with a reason."""

from __future__ import annotations

import dataclasses

import pytest

from autopilot.core import params as table
from autopilot.core.params import PARAMS, SPECS, ParamSet, as_real32
from sim_bridge.batch.lean import LeanFlight, Scenario
from sim_bridge.sweep import ranges_study as study
from sim_bridge.sweep import sim_keys
from sim_bridge.sweep.spec import Criterion, _criterion
from tests.unit.test_param_service import Link

SCENARIO = Scenario("land", study.FLIGHT["scenario"]["alt_m"], study.FLIGHT["scenario"]["hold_s"])
CRITERIA = [_criterion(m, text, "land") for m, text in study.DEMO_CRITERIA.items()]
FLOWN = [p.name for p in PARAMS if p.name not in study.NOT_FLOWN and p.name not in study.KEPT]


def misses(name: str, value: float, seed: int = 7) -> list[str]:
    """The criteria the study's flights (gust up and down, both reference profiles) miss with ``name = value``."""
    missed: list[Criterion] = []
    gusts = [0.0] if name in study.MODEL_LINK else study.GUST_N
    refs = [None] if name == "ALT_REF_ENABLE" else study.REFERENCE
    for gust in gusts:
        for ref in refs:
            values = {name: value} | ({} if ref is None else {"ALT_REF_ENABLE": ref})
            sim = {"gust_n": gust, "gust_at": study.GUST["sim.gust_at"], "gust_for": study.GUST["sim.gust_for"]}
            if name in study.MODEL_LINK:
                sim[study.MODEL_LINK[name][4:]] = value
            truth = sim_keys.config(sim)
            metrics, _ = LeanFlight(SCENARIO, truth, values, seed).fly()
            missed += [c for c in CRITERIA if not c.holds(metrics.get(c.metric))]
    return sorted({str(c) for c in missed})


@pytest.mark.closed_loop
@pytest.mark.parametrize("name", FLOWN)
def test_both_ends_of_the_range_fly(name):
    spec = SPECS[name]
    for value in (spec.min, spec.max):
        assert misses(name, value) == [], f"{name} = {value:g}"


@pytest.mark.closed_loop
@pytest.mark.parametrize("name, old_min", [("ALT_KP", 0.0), ("ALT_KD", 0.0)])
def test_the_old_ends_did_not_fly(monkeypatch, name, old_min):
    monkeypatch.setitem(table.SPECS, name, dataclasses.replace(SPECS[name], min=old_min))
    assert misses(name, old_min) != []


def test_every_parameter_is_flown_or_has_a_reason():
    assert set(FLOWN) | set(study.NOT_FLOWN) | set(study.KEPT) == {p.name for p in PARAMS}


@pytest.mark.unit
@pytest.mark.parametrize(
    "name, value, reason",
    [
        ("ALT_KP", 0.0, "ALT_KP: 0 outside [0.33, 1.1] 1/s^2"),
        ("ALT_KD", 0.0, "ALT_KD: 0 outside [1.1, 2.4] 1/s"),
        ("ALT_KI", 5.0, "ALT_KI: 5 outside [0, 0.6] 1/s^3"),
        ("DISARM_DELAY", 1.4e-45, "DISARM_DELAY: 1.4013e-45 is a subnormal REAL32: use 0 or a normal number"),
        ("MOT_SPIN_ARM", 1.4e-45, "MOT_SPIN_ARM: 1.4013e-45 is a subnormal REAL32: use 0 or a normal number"),
        ("MOT_SPIN_ARM", -1e-40, "is a subnormal REAL32"),
    ],
)
def test_param_set_refuses_with_a_reason_and_echoes_the_old_value(name, value, reason):
    link = Link()
    link.gcs.set(name.encode(), value)
    assert link.texts and reason in link.texts[-1][1]
    echo = link.gcs.replies[-1]
    assert (echo.param_id, echo.param_value) == (name, as_real32(SPECS[name].default))
    assert link.params[name] == SPECS[name].default


@pytest.mark.unit
@pytest.mark.parametrize("name, value", [("DISARM_DELAY", 0.0), ("MOT_SPIN_ARM", 0.0), ("MOT_SPIN_ARM", 1.2e-38)])
def test_zero_and_small_normal_values_are_still_accepted(name, value):
    link = Link()
    link.gcs.set(name.encode(), value)
    assert link.gcs.broadcasts and link.gcs.broadcasts[-1].param_value == as_real32(value)
    assert ParamSet().set(name, value) == (True, "")
