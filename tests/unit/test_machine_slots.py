"""Machine slots (sim_bridge/sitl/slots.py): at most ``slots`` holders at once, a waiting one let in when a holder
gives its slot back, and the count read from VTOL_TEST_SLOTS or the cores."""

from __future__ import annotations

import os
import threading

import pytest

from sim_bridge.sitl import instances, slots
from sim_bridge.sitl.slots import MachineSlot, machine_slots


@pytest.fixture
def lock_dir(monkeypatch, tmp_path):
    monkeypatch.setattr(instances, "LOCK_DIR", tmp_path)  # never the machine's own slots (the suite holds them)
    return tmp_path


def test_holders_take_distinct_slots_until_none_is_left(lock_dir):
    a, b = MachineSlot(2, prefer=1), MachineSlot(2, prefer=1)
    a.take()
    b.take()  # its preferred one is a's: the other
    assert a.held and b.held and not a.waited and not b.waited
    assert sorted(p.name for p in lock_dir.iterdir()) == ["test-slot-0.lock", "test-slot-1.lock"]
    c = MachineSlot(2)
    entered = threading.Event()

    def third() -> None:
        c.take()
        entered.set()

    waiter = threading.Thread(target=third, daemon=True)
    waiter.start()
    assert not entered.wait(0.5)  # both held: it waits (the bound only keeps a wrong pass from hanging)
    a.give_back()
    b.give_back()
    waiter.join(30.0)
    assert c.held
    c.give_back()
    assert not c.held


def test_take_is_idempotent_and_zero_slots_is_no_limit(lock_dir):
    a = MachineSlot(1)
    a.take()
    a.take()  # already held: no second lock, no wait on itself
    assert a.held and not a.waited
    a.give_back()
    before = sorted(lock_dir.iterdir())
    free = [MachineSlot(0) for _ in range(3)]
    for s in free:
        s.take()
    assert not any(s.held for s in free) and sorted(lock_dir.iterdir()) == before


def test_the_count_comes_from_the_environment_or_the_cores(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda _pid: {0, 1})
    monkeypatch.delenv(slots.SLOTS_ENV, raising=False)
    assert machine_slots() == 3
    monkeypatch.setenv(slots.SLOTS_ENV, "5")
    assert machine_slots() == 5
    monkeypatch.setenv(slots.SLOTS_ENV, "0")
    assert machine_slots() == 0
    monkeypatch.setenv(slots.SLOTS_ENV, "two")
    with pytest.raises(ValueError, match="VTOL_TEST_SLOTS='two'"):
        machine_slots()
