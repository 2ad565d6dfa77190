"""The hover throttle learnt in flight, closed loop (autopilot/core/hover.py): a 2.9 kg vehicle flown by an autopilot
that believes 2.5 kg learns its hover throttle in the first flight, saves it at disarm (MOT_HOVER_LEARN 2), and the
second flight, started from the saved table as after a reboot, takes off and holds on the learnt value."""

import math

import numpy as np
import pytest

from autopilot.core.model import GRAVITY_MPS2, VehicleModel
from autopilot.core.params import ParamSet
from autopilot.shell.param_service import non_default_values
from sim_bridge.batch.closed_loop import ClosedLoop
from sim_bridge.plant.dynamics import PlantParams
from sim_bridge.plant.imu import ImuConfig

pytestmark = pytest.mark.closed_loop

TRUE_MASS_KG = 2.9  # the autopilot's model: 2.5 kg
ALT_M, HOLD_S = 10.0, 45.0
TRUE_HOVER = math.sqrt(TRUE_MASS_KG * GRAVITY_MPS2 / VehicleModel().thrust_coeff_n) / VehicleModel().u_max  # 0.6218


def fly(params: ParamSet, imu: bool = True) -> dict:
    """Take off to ALT_M, hold HOLD_S, land until disarmed. The truth's distance from the reference, from the
    takeoff command on: its largest, its RMS, and its RMS in the hold once the takeoff is 15 s old."""
    loop = ClosedLoop(params, PlantParams(mass_kg=TRUE_MASS_KG), seed=1, imu=ImuConfig() if imu else None)
    loop.arm_and_takeoff(ALT_M)
    start_s = loop.time_s
    loop.run_for(HOLD_S + 8.0)
    tr = loop.trace.arrays()
    since = tr["t"] - start_s
    err = (tr["alt"] - tr["ref_alt"])[since >= 0.0]
    hold = (tr["alt"] - tr["ref_alt"])[since >= 15.0]
    assert loop.core.land().ok
    assert loop.run_until(lambda out: not out.armed, 60.0), "did not land and disarm"
    return {
        "max_m": float(np.max(np.abs(err))),
        "rms_m": float(np.sqrt(np.mean(err**2))),
        "hold_rms_m": float(np.sqrt(np.mean(hold**2))),
        "throttle": loop.core.hover.throttle,  # at disarm
    }


@pytest.fixture(scope="module")
def flights():
    first_params = ParamSet()
    first = fly(first_params)
    # What the parameter file keeps (the non-default values), loaded into a fresh table: a reboot.
    stored = non_default_values(first_params)
    second = fly(ParamSet(stored))
    return first, stored, second


def test_the_first_flight_learns_the_true_hover_throttle_and_saves_it_at_disarm(flights):
    first, stored, _ = flights
    assert abs(1.0 / math.sqrt(3.0) - TRUE_HOVER) > 0.04  # the model is far off: 0.5774
    assert first["throttle"] == pytest.approx(TRUE_HOVER, rel=0.005)  # 45 s of hover: 4.5 time constants
    assert stored == {"MOT_THST_HOVER": pytest.approx(first["throttle"], rel=1e-6)}


def test_the_second_flight_takes_off_and_holds_on_the_learnt_value(flights):
    first, _, second = flights
    # The first takeoff, on the model's hover throttle, trails the reference by 0.30 m until the measured disturbance
    # has caught up; the second follows it within 0.035 m (RMS 0.060 m and 0.015 m).
    assert second["max_m"] < 0.25 * first["max_m"]
    assert second["rms_m"] < 0.25 * first["rms_m"]
    assert second["throttle"] == pytest.approx(TRUE_HOVER, rel=0.002)


def test_learning_hands_over_to_the_disturbance_without_costing_the_hold():
    """While it learns, what the controller cancels (the measured disturbance) gives up what the learnt thrust
    explains, at once: the first flight holds as closely as the same flight with learning off. Without an IMU nothing
    is learnt and nothing saved."""
    off = fly(ParamSet({"MOT_HOVER_LEARN": 0}))
    learning = fly(ParamSet())
    assert learning["hold_rms_m"] < 1.2 * off["hold_rms_m"]
    params = ParamSet()
    without = fly(params, imu=False)
    assert params.as_dict() == ParamSet().as_dict() and params.drain_saved() == []
    assert without["throttle"] == 1.0 / math.sqrt(3.0)
