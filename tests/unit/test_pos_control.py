"""The position-control part alone (autopilot.core.pos_control): targets, stops, the landing descent, the frozen
integrator and the spool-down, on made-up estimates."""

import math

import pytest

from autopilot.core.estimator import Estimate
from autopilot.core.model import VehicleModel
from autopilot.core.params import ParamSet
from autopilot.core.pos_control import MIN_HOLD_ALT_M, PosControl, alt_refusal
from autopilot.core.reference import stopping_point

pytestmark = pytest.mark.unit

DT = 0.01


def est(alt_m: float, climb_mps: float = 0.0) -> Estimate:
    return Estimate(alt_m, climb_mps, 0.01, 0.01, True)


def made(**params: float) -> tuple[PosControl, VehicleModel]:
    p = ParamSet(params)
    model = VehicleModel.from_params(p)
    return PosControl(model, p), model


def test_the_shaped_path_climbs_to_the_target_within_its_limits():
    pos, _ = made()
    pos.restart(0.0)
    pos.set_target(5.0)
    e, climbs = est(0.0), []
    for _ in range(1500):
        sp, _u, _terms = pos.fly(e, DT, 0.0, 0, None, 0.0)
        e = est(sp.alt_m, sp.climb_mps)
        climbs.append(sp.climb_mps)
    assert sp.alt_m == pytest.approx(5.0) and max(climbs) <= pos.default_limits().climb_max_mps + 1e-9
    assert pos.arrived(5.0, 0.2) and not pos.arrived(4.0, 0.2)


def test_a_landing_descends_at_its_sink_rate_with_no_floor():
    pos, _ = made()
    pos.restart(0.05)
    for _ in range(10):
        sp, _u, _terms = pos.fly(est(0.05), DT, 0.0, 0, 0.5, 0.0)
    assert sp.climb_mps == -0.5 and sp.alt_m == pytest.approx(0.0, abs=1e-12) and sp.accel_mps2 == 0.0
    sp, _u, _terms = pos.fly(est(0.0), DT, 0.0, 0, 0.5, 0.0)
    assert sp.alt_m < 0.0


def test_a_held_integrator_learns_nothing_and_the_spool_brings_the_thrust_to_idle():
    pos, model = made()
    pos.restart(10.0)
    pos.set_target(12.0)
    _sp, u_free, terms = pos.fly(est(10.0), DT, 0.0, 0, None, 0.0)
    assert terms.integral_ms > 0.0
    held, _ = made()
    held.restart(10.0)
    held.set_target(12.0)
    _sp, u_held, terms_held = held.fly(est(10.0), DT, 0.0, 1, None, 0.0)
    assert held.controller.integral_ms == 0.0 and u_held == u_free  # the command is the same; the memory is not
    spooled, _ = made()
    spooled.restart(0.0)
    _sp, u_idle, _t = spooled.fly(est(0.0), DT, 0.0, 0, 0.5, 1.0)
    assert u_idle == pytest.approx(spooled.u_spin_arm)


def test_stop_and_hold_targets():
    pos, _ = made()
    pos.stop(est(10.0, 2.0))
    assert pos.target() == stopping_point(10.0, 2.0, pos.default_limits())
    pos.hold(est(0.1, 0.0))
    assert pos.target() == MIN_HOLD_ALT_M


@pytest.mark.parametrize(("alt", "ok"), [(10.0, True), (0.0, False), (-1.0, False), (math.nan, False), (121.0, False)])
def test_altitudes_accepted(alt, ok):
    assert (alt_refusal(alt, 120.0) == "") is ok
