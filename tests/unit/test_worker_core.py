"""Under pytest-xdist each worker's vehicles are pinned to the worker's own core (a lockstep pair runs on one core:
two workers' pairs on the same core would take turns on it while the other idles)."""

from __future__ import annotations

import os

import pytest

from sim_bridge.sitl.instances import core_for
from sim_bridge.sitl.pytest_plugin import claim_instance, worker_core


@pytest.fixture
def two_cores(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda _pid: {0, 1})
    return [0, 1]


@pytest.mark.parametrize("worker, core", [("gw0", 0), ("gw1", 1), ("gw2", 0), ("gw3", 1)])
def test_a_worker_claims_an_instance_pinned_to_its_own_core(monkeypatch, two_cores, worker, core):
    monkeypatch.setenv("PYTEST_XDIST_WORKER", worker)
    assert worker_core() == core
    held = []
    try:
        for _ in range(3):  # the next ones too, while the first are held
            instance, lock = claim_instance()
            held.append(lock)
            assert core_for(instance, two_cores) == core, (worker, instance)
    finally:
        for lock in held:
            lock.close()


@pytest.mark.parametrize("worker", ["", "master", "gwx"])
def test_outside_xdist_no_core_is_preferred(monkeypatch, two_cores, worker):
    monkeypatch.setenv("PYTEST_XDIST_WORKER", worker)
    assert worker_core() is None


def test_one_core_prefers_none(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda _pid: {3})
    monkeypatch.setenv("PYTEST_XDIST_WORKER", "gw1")
    assert worker_core() is None
