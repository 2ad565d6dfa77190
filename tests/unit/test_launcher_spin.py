"""vtol-sitl's core plan: a lockstep pair shares one core, except one flat-out instance that busy-waits on two."""

import os
from pathlib import Path

import pytest

from sim_bridge.sitl.launcher import SPIN_US, Instance, spin_us_for

pytestmark = pytest.mark.unit


def test_only_one_flat_out_instance_spins():
    assert spin_us_for(0.0, 1) == SPIN_US > 0
    assert spin_us_for(0.0, 1, no_spin=True) == 0
    assert spin_us_for(1.0, 1) == 0  # paced: the waits are long, spinning would only burn a core
    assert spin_us_for(0.0, 3) == 0  # three pairs cannot have two cores each


def test_spinning_pair_gets_two_cores_and_the_flag(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    inst = Instance(3, Path("logs"), Path("state"), spin_us=500)
    assert inst.spinning
    assert inst.cores() == {"sim": 1, "autopilot": 0}
    for what in ("sim", "autopilot"):
        cmd = inst._cmd(what)
        assert cmd[cmd.index("--spin-us") + 1] == "500"
    polite = Instance(3, Path("logs"), Path("state"))
    assert not polite.spinning and polite.cores() == {"sim": 1, "autopilot": 1}
    assert "--spin-us" not in polite._cmd("sim") + polite._cmd("autopilot")


def test_no_spinning_on_one_cpu_in_realtime_or_unpinned(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    assert not Instance(0, Path("l"), Path("s"), spin_us=500).spinning
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    assert not Instance(0, Path("l"), Path("s"), spin_us=500, realtime=True).spinning
    assert not Instance(0, Path("l"), Path("s"), spin_us=500, pin=False).spinning
