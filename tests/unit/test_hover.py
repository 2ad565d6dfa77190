"""The hover throttle learnt in flight (autopilot/core/hover.py): ArduCopter's filter and conditions, the mapping the
controller gets from it, the hand-over to the disturbance observer, and MOT_HOVER_LEARN's save at disarm reaching the
parameter file through the parameter service."""

import math

import numpy as np
import pytest

from autopilot.core.controller import AltitudeController, PidGains, Setpoint
from autopilot.core.estimator import Estimate
from autopilot.core.hover import HOVER_MAX, HOVER_MIN, HOVER_TC_S, HoverThrottle
from autopilot.core.model import GRAVITY_MPS2, VehicleModel
from autopilot.core.params import ParamSet, as_real32
from autopilot.shell.param_service import ParamStore

from .param_rig import Link

pytestmark = pytest.mark.unit

DT_S = 0.01
MODEL = VehicleModel()  # what the autopilot believes: 2.5 kg, k_u 30 N, T_max 3 m g
HOLD = Setpoint(10.0)  # a hold: no climb asked for


def true_hover_throttle(mass_kg: float) -> float:
    """The hover command of a vehicle of ``mass_kg`` (the model's k_u) over the model's output range."""
    return math.sqrt(mass_kg * GRAVITY_MPS2 / MODEL.thrust_coeff_n) / MODEL.u_max


class Imu:
    """The estimator's IMU as the part reads it: predicting from it (``on``), the last accepted acceleration."""

    def __init__(self) -> None:
        self.on, self.accel_up_mps2 = False, math.nan


class Rig:
    """The part with recording collaborators (the controller's ratio, the observer's shifts)."""

    def __init__(self, **values: float) -> None:
        self.params = ParamSet(values)
        self.ratios: list[float] = []
        self.shifts: list[float] = []
        self.hover = HoverThrottle(self.params, self.ratios.append, self.shifts.append)
        self.imu = Imu()

    def fly(self, seconds: float, u: float, flying: bool = True, setpoint: Setpoint = HOLD, climb_mps: float = 0.0,
            accel_mps2: float = 0.0, manual: bool = False, predicting: bool = True, noise: float = 0.0,
            alt_m: float | None = None) -> None:  # fmt: skip
        rng = np.random.default_rng(5)
        est = Estimate(setpoint.alt_m if alt_m is None else alt_m, climb_mps, 0.01, 0.01, True)
        imu = self.imu
        imu.on = predicting
        for _ in range(round(seconds / DT_S)):
            imu.accel_up_mps2 = accel_mps2 + noise * float(rng.standard_normal())
            self.hover.update(imu, flying, manual, u, setpoint, est, DT_S)


@pytest.mark.parametrize("mass_kg", [2.9, 2.1])
def test_converges_to_the_true_hover_throttle_with_arducopters_time_constant(mass_kg):
    rig = Rig()
    start = rig.hover.throttle
    target = true_hover_throttle(mass_kg)
    u = target * MODEL.u_max  # a steady hover: the command is the vehicle's hover command
    gaps = []
    for _ in range(3):
        rig.fly(HOVER_TC_S, u, noise=0.05)
        gaps.append((target - rig.hover.throttle) / (target - start))
    # A first-order filter with ArduCopter's 10 s: e^-1, e^-2, e^-3 of the gap left after one, two, three of them.
    assert gaps == pytest.approx([math.exp(-1), math.exp(-2), math.exp(-3)], rel=0.01)
    assert rig.hover.learnt and rig.hover.active
    assert rig.hover.ratio == pytest.approx((1.0 / math.sqrt(3.0)) / rig.hover.throttle, rel=1e-4)


@pytest.mark.parametrize(
    "case",
    [
        dict(flying=False),  # on the ground (or disarmed)
        dict(alt_m=0.8),  # taking off, not yet 1 m up (PX4's "in air"): perhaps still on the ground
        dict(climb_mps=0.7),  # climbing faster than ArduCopter's 0.6 m/s
        dict(climb_mps=-0.7),
        dict(setpoint=Setpoint(10.0, climb_mps=0.5)),  # a climb asked for
        dict(accel_mps2=1.5),  # accelerating: the command is not the hover command
        dict(manual=True),  # a mode flying the pilot's throttle
        dict(predicting=False),  # the estimator does not predict from the accelerometer (the paper's model does)
    ],
    ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()),
)
def test_learns_nothing_outside_a_steady_automatic_hover(case):
    rig = Rig()
    before = rig.hover.throttle
    u = true_hover_throttle(2.9) * MODEL.u_max
    rig.fly(1.0, u, **(case | {"flying": False}))  # the acceleration's low-pass settles first
    rig.fly(5.0, u, **case)
    assert rig.hover.throttle == before and not rig.hover.learnt


def test_learn_zero_uses_the_parameter_as_it_is():
    rig = Rig(MOT_HOVER_LEARN=0, MOT_THST_HOVER=0.6)
    rig.fly(5.0, true_hover_throttle(2.9) * MODEL.u_max)
    assert rig.hover.throttle == as_real32(0.6) and not rig.hover.learnt
    assert rig.ratios[-1] == pytest.approx((1.0 / math.sqrt(3.0)) / as_real32(0.6))
    rig.hover.disarmed()
    assert rig.params.drain_saved() == []


def test_the_model_maps_exactly_as_the_model_and_only_while_predicting_from_the_accelerometer():
    rig = Rig(MOT_THST_HOVER=0.65)
    assert rig.hover.ratio == 1.0  # no IMU: the model's mapping, whatever the parameter
    rig.fly(0.05, 1.0, flying=False)
    assert rig.hover.ratio == pytest.approx((1.0 / math.sqrt(3.0)) / as_real32(0.65))
    rig.fly(0.5, 1.0, flying=False, predicting=False)  # the model predicting again: the model's mapping
    assert rig.hover.ratio == 1.0
    rig.params.set("MOT_THST_HOVER", 0.0)  # 0: the model's hover throttle, exactly
    rig.fly(0.05, 1.0, flying=False)
    assert rig.hover.active and rig.ratios[-1] == 1.0


def test_a_value_below_arducopters_minimum_is_used_as_the_minimum():
    rig = Rig(MOT_THST_HOVER=0.05)
    assert rig.hover.throttle == HOVER_MIN
    rig.fly(HOVER_TC_S * 10, 0.9 * MODEL.u_max)  # a vehicle hovering at 0.9 learns no more than the maximum
    assert rig.hover.throttle == HOVER_MAX


@pytest.mark.parametrize("learn, saved", [(2, True), (1, False)])
def test_learn_two_saves_at_disarm_learn_one_keeps_it_for_the_run(learn, saved):
    rig = Rig(MOT_HOVER_LEARN=learn)
    rig.fly(30.0, true_hover_throttle(2.9) * MODEL.u_max)
    learnt = rig.hover.throttle
    rig.hover.disarmed()
    assert (rig.params["MOT_THST_HOVER"] == as_real32(learnt)) is saved
    assert rig.params.drain_saved() == (["MOT_THST_HOVER"] if saved else [])
    rig.fly(0.05, 0.0, flying=False)  # the next tick re-reads the table: the learnt value stays in use either way
    assert rig.hover.throttle == pytest.approx(learnt, abs=1e-7)
    rig.hover.disarmed()  # a flight that learnt nothing more saves nothing
    assert rig.params.drain_saved() == []


def test_setting_the_parameters_restarts_the_learning_from_mot_thst_hover():
    rig = Rig()
    rig.fly(20.0, true_hover_throttle(2.9) * MODEL.u_max)
    rig.hover.disarmed()  # saved
    assert rig.params["MOT_THST_HOVER"] > 0.6
    rig.params.set("MOT_THST_HOVER", 0.0)  # the reset: back to the model's
    rig.fly(0.01, 0.0, flying=False)
    assert rig.hover.throttle == 1.0 / math.sqrt(3.0) and not rig.hover.learnt
    rig = Rig(MOT_HOVER_LEARN=1)
    rig.fly(20.0, true_hover_throttle(2.9) * MODEL.u_max)
    rig.params.set("MOT_HOVER_LEARN", 0)  # learnt for the run only; learning off uses the parameter, 0: the model's
    rig.fly(0.01, 0.0, flying=False)
    assert rig.hover.throttle == 1.0 / math.sqrt(3.0) and rig.hover.ratio == 1.0


def test_the_observer_takes_over_what_the_learnt_thrust_no_longer_explains():
    rig = Rig()
    u = true_hover_throttle(2.9) * MODEL.u_max
    d_mps2 = GRAVITY_MPS2 * (1.0 - 2.9 / 2.5)  # what the observer estimates of a 2.9 kg vehicle on the model's thrust
    k_per_kg = MODEL.thrust_coeff_n / MODEL.mass_kg
    old_ratio = rig.hover.ratio
    rig.fly(20.0, u)
    d_mps2 += sum(rig.shifts)
    # The reported thrust, k_u (u ratio)^2, and the observer's estimate predict the same acceleration as before.
    before = k_per_kg * (u * old_ratio) ** 2 + GRAVITY_MPS2 * (1.0 - 2.9 / 2.5)
    assert k_per_kg * (u * rig.hover.ratio) ** 2 + d_mps2 == pytest.approx(before, abs=1e-9)
    # ... and it is left with what the learnt hover throttle does not yet explain: g (1 - (h_true / h)^2).
    assert d_mps2 == pytest.approx(
        GRAVITY_MPS2 * (1.0 - (true_hover_throttle(2.9) / rig.hover.throttle) ** 2), rel=0.01
    )
    assert abs(d_mps2) < 0.2 * GRAVITY_MPS2 * (2.9 / 2.5 - 1.0)


@pytest.mark.parametrize("accel_mps2", [-3.0, 0.0, 2.0, 9.0])
def test_the_controller_maps_a_demand_through_the_hover_command(accel_mps2):
    gains = PidGains(0.0, 0.0, 0.0, 0.0, 0.0)  # the demand is the feed-forward alone
    model_h = 1.0 / math.sqrt(3.0)
    for h in (model_h, 0.62):
        ctl = AltitudeController(MODEL, gains)
        ctl.set_hover_ratio(model_h / h)
        u, terms = ctl.update(10.0, 0.0, Setpoint(10.0, accel_mps2=accel_mps2), DT_S)
        expected = h * MODEL.u_max * math.sqrt((GRAVITY_MPS2 + accel_mps2) / GRAVITY_MPS2)
        assert u == pytest.approx(min(expected, MODEL.u_max), rel=1e-12)
        assert terms.saturation == (1 if expected >= MODEL.u_max else 0)


def test_a_save_by_the_vehicle_reaches_the_file_and_every_ground_station(tmp_path):
    store = ParamStore(tmp_path / "params.json")
    sent: list = []
    link = Link({"store": store, "broadcast": sent.append})
    link.params.save("MOT_THST_HOVER", 0.62)
    link.service.poll()
    assert store.close(timeout_s=2.0)
    assert store.load() == ({"MOT_THST_HOVER": as_real32(0.62)}, None)
    assert [(m.param_id, m.param_value) for m in sent] == [("MOT_THST_HOVER", as_real32(0.62))]
    link.service.poll()
    assert len(sent) == 1  # announced once
