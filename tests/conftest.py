"""The suite shares the machine with any other suite on it (another checkout's, a second ``make test``): each
xdist worker holds a machine slot while it runs a module (see sim_bridge/sitl/slots.py), so at most
``machine_slots()`` modules run at once however many suites are started.

``--reverse-within-modules`` runs each module's tests in the reverse of their order in the file: an audit that each
test stands alone (a test that needs an earlier one's state, a stored mission, a vehicle in the air, fails)."""

from __future__ import annotations

import pytest

from sim_bridge.sitl.pytest_plugin import worker_index
from sim_bridge.sitl.slots import MachineSlot, machine_slots

_slot = MachineSlot(machine_slots(), worker_index() or 0)


def pytest_addoption(parser):
    parser.addoption(
        "--reverse-within-modules",
        action="store_true",
        help="run each module's tests in reverse order (an audit: every test must stand alone)",
    )


def pytest_collection_modifyitems(config, items):
    if not config.getoption("--reverse-within-modules"):
        return
    modules: dict = {}
    for item in items:  # each module's tests together, the modules in their order
        modules.setdefault(item.path, []).append(item)
    items[:] = [item for tests in modules.values() for item in reversed(tests)]


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_setup(item):
    _slot.take()  # a module's first test: before its fixtures start a vehicle (held until the module's end)
    yield


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_teardown(item, nextitem):
    yield  # the module's fixtures (its vehicle) are torn down by now
    if nextitem is None or nextitem.path != item.path:
        _slot.give_back()
