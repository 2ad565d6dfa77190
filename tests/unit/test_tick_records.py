"""The records built every tick with ``new_record`` (no field count check of their own) hold every field, and the
tick's written-out shortcuts (the plant's end of step, the barometer zero's ``done``) agree with what they replace."""

import math

import pytest

from autopilot.core.baro_alt import BaroZero
from autopilot.core.flight import CoreInputs, FlightCore, FlightState
from autopilot.core.hotpath import clamp, new_record
from autopilot.core.params import ParamSet
from sim_bridge.plant.baro import isa_pressure_hpa
from sim_bridge.plant.dynamics import PlantParams, VerticalPlant

pytestmark = pytest.mark.unit

DT_S = 0.01


def _whole(record) -> None:
    """A NamedTuple with exactly its fields, equal to the one its class call builds."""
    cls = type(record)
    assert len(record) == len(cls._fields), f"{cls.__name__}: {len(record)} values for {len(cls._fields)} fields"
    assert record == cls(*record)


def _fly(params: dict, disturbance=None):
    """Take off to 3 m, hold, land: every tick's outputs and plant states."""
    core, plant = FlightCore(ParamSet(params)), VerticalPlant(disturbance=disturbance, substeps=1)
    outs, states = [], []
    for k in range(4000):
        t = k * DT_S
        if k == 200:
            assert core.arm().ok and core.takeoff(3.0).ok
        if k == 1200:
            assert core.land().ok
        inp = new_record(CoreInputs, (t, isa_pressure_hpa(plant.alt_m), 15.0, None, None, None, None))
        _whole(inp)
        out = core.step(inp, DT_S)
        outs.append(out)
        states.append(plant.step(out.u, DT_S))
        if k > 1200 and not core.armed:
            break
    return outs, states, plant


@pytest.mark.parametrize("ref_enable", [1, 0])
def test_every_tick_record_has_all_its_fields(ref_enable):
    outs, states, _ = _fly({"ALT_REF_ENABLE": ref_enable})
    seen = {FlightState(o.state) for o in outs}
    assert {FlightState.TAKEOFF, FlightState.IN_AIR, FlightState.LANDING} <= seen
    assert not outs[-1].armed, "the flight lands and disarms"
    for out in outs:
        _whole(out)
        _whole(out.estimate)
        _whole(out.setpoint)
        for part in (out.terms, out.est_status):
            if part is not None:
                _whole(part)
    assert any(o.terms is not None for o in outs) and any(o.est_status is not None for o in outs)
    for st in states:
        _whole(st)


@pytest.mark.parametrize("gust_n", [0.0, 6.0])
def test_plant_step_returns_the_state_it_reads_back(gust_n):
    """step()'s record is state(thrust) after it, and its acceleration the model's, with and without a disturbance."""
    disturbance = (lambda t: gust_n if 1.0 <= t < 2.0 else 0.0) if gust_n else None
    plant = VerticalPlant(PlantParams(), disturbance=disturbance, substeps=1)
    for k in range(1000):
        u = 0.0 if k > 300 else (1.2 if k < 150 else 0.85)  # climb, sink, cut: airborne and on the ground
        st = plant.step(u, DT_S)
        assert st == plant.state(st.thrust_n)
        if not st.on_ground:
            assert st.accel_mps2 == plant._accel(st.time_s, st.climb_mps, st.thrust_n)
    assert plant.state().on_ground


def test_plant_u_max_follows_a_new_parameter_set():
    plant = VerticalPlant(PlantParams())
    assert plant.clamp_u(10.0) == PlantParams().u_max
    plant.p = PlantParams(mass_kg=4.0)
    assert plant.clamp_u(10.0) == PlantParams(mass_kg=4.0).u_max
    assert plant.clamp_u(math.nan) == 0.0


def test_baro_zero_done_tracks_the_ground_pressure():
    zero = BaroZero(0.05)
    assert not zero.done
    for _ in range(5):
        assert math.isnan(zero.add(1000.0, DT_S))
    assert zero.done and zero.ground_hpa == 1000.0
    assert zero.add(1000.0, DT_S) == 0.0
    zero.restart()
    assert not zero.done and math.isnan(zero.add(1000.0, DT_S))


def test_clamp_is_min_max_bit_for_bit():
    """NaN, infinities and signed zeros in any position give what min(max(x, lo), hi) gives."""
    values = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 2.5, 5e-324)
    for x in values:
        for lo in values:
            for hi in values:
                want, got = min(max(x, lo), hi), clamp(x, lo, hi)
                assert repr(got) == repr(want), (x, lo, hi)
