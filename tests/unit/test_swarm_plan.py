"""vtol-sitl -n N: the instance numbers a swarm gets (every vehicle on its documented ports, none shared)."""

import itertools
import os
from pathlib import Path

import pytest

from autopilot.core.errors import ConfigError
from autopilot.wire.instance import MAX_INSTANCE, USABLE, plan, ports
from sim_bridge.sitl import launcher

pytestmark = pytest.mark.unit


def numbers_for(argv, monkeypatch, taken=()):
    """The instances ``vtol-sitl argv`` would start, with ``taken`` held by other runs (no sockets, no locks)."""
    monkeypatch.setattr(launcher, "ports_free", lambda i, gcs=True: i not in taken)

    def claim(first, last):
        if first in taken:
            raise RuntimeError("held")
        return first, None

    monkeypatch.setattr(launcher, "claim_instance", claim)
    args = launcher.build_parser().parse_args(argv)
    launcher._check_options(args)
    return launcher._instance_numbers(args, [])


def port_sets(numbers):
    return [set(ports(i).values()) for i in numbers]


def assert_disjoint(numbers):
    for (i, a), (j, b) in itertools.combinations(zip(numbers, port_sets(numbers)), 2):
        assert not a & b, f"instances {i} and {j} share {a & b}"


def test_twenty_vehicles_get_pairwise_disjoint_documented_ports(monkeypatch):
    numbers = numbers_for(["-n", "20"], monkeypatch)
    assert len(numbers) == len(set(numbers)) == 20
    assert numbers[0] == 0 and numbers == sorted(numbers)
    assert_disjoint(numbers)
    assert sum(len(s) for s in port_sets(numbers)) == 4 * 20  # four ports each, as the formula documents them
    # Instance 10's MAVSDK port would be instance 0's QGC port: the plan passes it (and 20) by.
    assert ports(10)["mavsdk"] == ports(0)["qgc"] and 10 not in numbers and 20 not in numbers


@pytest.mark.parametrize("argv", [["-n", "12", "--first-instance", "5"], ["-n", "30", "--first-instance", "3"]])
def test_no_vehicle_listens_on_instance_0s_qgc_port(monkeypatch, argv):
    """A vehicle of another run on instance 0 (or QGroundControl on 14550) never meets a swarm's MAVSDK port."""
    numbers = numbers_for(argv, monkeypatch)
    assert len(numbers) == int(argv[1]) and numbers[0] == int(argv[3])
    assert ports(0)["qgc"] not in set().union(*port_sets(numbers))
    assert_disjoint(numbers + [0])


def test_first_free_passes_by_taken_instances_and_instance_0s_qgc_port(monkeypatch):
    numbers = numbers_for(["-n", "12", "--first-free"], monkeypatch, taken={0, 3})
    assert numbers == [1, 2, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14]
    assert ports(0)["qgc"] not in set().union(*port_sets(numbers))


def test_any_two_usable_instances_share_no_port():
    """Two separate vtol-sitl runs never clash either: all 91 usable numbers are pairwise disjoint."""
    assert len(USABLE) == 91
    assert_disjoint(sorted(USABLE))
    assert len(plan(91)) == 91


def test_a_swarm_with_gaps_still_splits_evenly_over_two_cores(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    numbers = numbers_for(["-n", "20"], monkeypatch)
    cores = [launcher.Instance(i, Path("l"), Path("s")).cores()["sim"] for i in numbers]
    assert cores.count(0) == cores.count(1) == 10


@pytest.mark.parametrize(
    "argv,words",
    [
        (["-n", "92"], "-n 92 from instance 0: only 91 vehicles fit in instances 0..99 with ports of their own"),
        (["-n", "90", "--first-instance", "5"], "use -n 86 or fewer, or a lower --first-instance"),
        (["-n", "0"], "-n 0: start at least 1 vehicle"),
        (["--first-instance", "10"], "--first-instance 10: use 0..99 but not 10, 20, ..."),
        (["--first-instance", "100"], "--first-instance 100: use 0..99"),
    ],
)
def test_impossible_swarms_are_refused_in_one_line(argv, words, capsys):
    assert launcher.main(argv + ["--log-dir", "/nonexistent/l", "--state-dir", "/nonexistent/s"]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1 and err.startswith("vtol-sitl: ")


def test_too_few_free_instances_says_so(monkeypatch):
    with pytest.raises(launcher._Refused, match="only 2 of the 3 usable instances from there are free"):
        numbers_for(["-n", "3", "--first-free", "--first-instance", "97"], monkeypatch, taken={98})
    with pytest.raises(ConfigError, match="only 91 vehicles fit"):
        plan(MAX_INSTANCE)


def test_without_first_free_a_taken_instance_is_refused_not_passed_by(monkeypatch):
    with pytest.raises(launcher._Refused, match="instance 4: its sim port 4600 or TCP port 5800 is in use"):
        numbers_for(["-n", "6", "--first-instance", "2"], monkeypatch, taken={4})
