"""Every ``sim.*`` key of a sweep is a ``vtol-sim`` option with the same default and meaning; ``--ku`` and
``--drag`` reach the simulated plant; a lean flight and the sim's plant agree on what a sim.* value does."""

from __future__ import annotations

import dataclasses

import pytest

from autopilot.core.errors import ConfigError
from sim_bridge.batch.lean import SimTruth
from sim_bridge.sim.cli import build_parser
from sim_bridge.sim.config import SimConfig
from sim_bridge.sim.process import Sim
from sim_bridge.sweep.spec import SIM_KEYS

pytestmark = pytest.mark.unit


def test_every_sim_key_is_a_vtol_sim_option_with_the_same_default():
    defaults = vars(build_parser().parse_args([]))
    for key in SIM_KEYS:
        assert key in defaults, f"sim.{key} has no vtol-sim option --{key.replace('_', '-')}"
        assert getattr(SimTruth(), key) == defaults[key], key


@pytest.mark.parametrize(
    "argv, message",
    [(["--ku", "0"], "--ku 0.0: must be > 0"), (["--drag", "-1"], "--drag -1.0: must be >= 0")],
)
def test_new_options_are_checked(argv, message):
    with pytest.raises(ConfigError, match=message):
        SimConfig.from_args(build_parser().parse_args(argv))


def test_ku_and_drag_reach_the_sim_plant_as_the_lean_flight_builds_it():
    args = ["--ku", "33", "--drag", "1.0", "--mass", "2.2", "--port", "0"]
    sim = Sim(SimConfig.from_args(build_parser().parse_args(args)))
    try:
        lean = dataclasses.replace(SimTruth(), ku=33.0, drag=1.0, mass=2.2).plant()
        assert sim.plant.p == lean.p
        assert sim.plant.p.thrust_coeff_n == 33.0 and sim.plant.p.drag_nspm == 1.0
    finally:
        sim.close()
