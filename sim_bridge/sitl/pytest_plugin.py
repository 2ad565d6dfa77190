"""pytest plugin (entry point ``pytest11``): a ``sitl`` fixture that flies a real lockstep vehicle.

    def test_hover(sitl):
        sitl.client.arm(); sitl.client.takeoff(5)
        sitl.client.wait_altitude(5, tol_m=0.3, hold_s=3, vehicle_s=30)

Each vehicle gets an instance number nobody else holds (a lock file per instance, and its ports checked
free), so parallel pytest workers never clash. The client reads the vehicle's TCP port, so in lockstep it loses no
message: the vehicle's clock waits while the client cannot take more (docs/pytest-plugin.md). Teardown terminates,
waits, then kills; the processes' logs and the .tlog are kept in pytest's tmp folder and their path is printed when
a test fails.
``sitl_factory(**options)`` starts more or differently configured vehicles.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from gcs_scripts.client import VehicleClient

from .instances import claim_instance as launcher_claim
from .launcher import Instance

FIRST_TEST_INSTANCE = 11


def claim_instance(first: int = FIRST_TEST_INSTANCE, last: int = 99):
    """(instance, lock file): the launcher's claim, from the first test instance on. Under pytest-xdist a worker
    takes, while one is free, an instance whose lockstep pair is pinned to the worker's own core
    (:func:`worker_core`): a lockstep pair runs on one core, so two workers' vehicles pinned to the same core would
    take turns on it while the other core idles."""
    core = worker_core()
    if core is not None:
        try:
            return launcher_claim(first, last, core=core)
        except RuntimeError:
            pass  # none of the worker's own is free: any free one
    return launcher_claim(first, last)


def worker_index() -> int | None:
    """K of pytest-xdist worker ``gwK``; None outside xdist."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    return int(worker[2:]) if worker.startswith("gw") and worker[2:].isdigit() else None


def worker_core() -> int | None:
    """The core of pytest-xdist worker ``gwK`` (the K-th usable core, in turn); None outside xdist or on one core."""
    k = worker_index()
    cpus = sorted(os.sched_getaffinity(0))
    if k is None or len(cpus) < 2:
        return None
    return cpus[k % len(cpus)]


def vehicle_urls(p: dict[str, int]) -> dict[str, str]:
    """The URLs a test's clients meet an instance at, from its ``ports``: known before the vehicle starts, so a ground
    station can be up first."""
    return {
        "gcs": f"udpin:127.0.0.1:{p['qgc']}",
        "mavsdk": f"udpin://127.0.0.1:{p['mavsdk']}",
        "mavproxy": f"udpin:127.0.0.1:{p['qgc']}",
        "tcp": f"tcp:127.0.0.1:{p['tcp']}",
    }


class SitlVehicle:
    """A running sim + autopilot, its URLs, logs and a connected :class:`VehicleClient`."""

    def __init__(
        self,
        instance: int,
        lock,
        root: Path,
        connect: bool = True,
        timeout_s: float = 20.0,
        client: str = "tcp",
        **options,
    ) -> None:
        self.instance = instance
        self._lock = lock
        self.root = root
        self.truth_csv = root / "truth.csv"
        sim_args = list(options.pop("sim_args", [])) + ["--truth-csv", str(self.truth_csv)]
        self.proc = Instance(instance, root / "logs", root / "state", sim_args=sim_args, **options)
        p = self.proc.ports
        self.sysid = instance + 1
        self.urls = vehicle_urls(p)
        self.client: VehicleClient | None = None
        self.proc.start()
        if connect:
            self.client = VehicleClient(self.urls[client], timeout_s=timeout_s).connect()

    @property
    def mav(self):
        """The ready pymavlink connection (``mavutil`` object) of :attr:`client`."""
        return self.client.conn

    @property
    def log_dir(self) -> Path:
        return self.proc.log_dir

    def tlogs(self) -> list[Path]:
        return sorted(self.proc.log_dir.glob("*.tlog"))

    def stop_sim(self, kill: bool = True) -> None:
        self.proc.stop_one("sim", kill=kill)

    def start_sim(self) -> None:
        self.proc.start(("sim",))

    def stop_autopilot(self, kill: bool = True) -> None:
        self.proc.stop_one("autopilot", kill=kill)

    def start_autopilot(self) -> None:
        self.proc.start(("autopilot",))

    def restart(self) -> None:
        """Stop both processes (the autopilot closes its tlog) and start them again on the same instance and state
        folder (its parameters kept, a new tlog begun); a connected client is replaced by a new one."""
        client = self.client
        if client is not None:
            client.close()
        self.proc.stop()
        self.proc.start()
        if client is not None:
            self.client = VehicleClient(client.url, timeout_s=client.timeout_s).connect()

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        self.proc.stop()
        if self._lock is not None:
            self._lock.close()
            self._lock = None


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f"rep_{rep.when}", rep)


@pytest.fixture
def sitl_factory(request, tmp_path):
    """``sitl_factory(**options)`` → :class:`SitlVehicle`; options: speed, realtime, seed, rate_hz, sim_args,
    autopilot_args, connect (default True), client (the ``urls`` key it connects to: ``tcp``, the default, or
    ``gcs``), instance (default: the first free from 11)."""
    started: list[SitlVehicle] = []

    def make(**options) -> SitlVehicle:
        instance = options.pop("instance", None)
        if instance is None:
            instance, lock = claim_instance()
        else:
            instance, lock = claim_instance(instance, instance)
        root = tmp_path / f"vehicle-{instance}"
        vehicle = SitlVehicle(instance, lock, root, **options)
        started.append(vehicle)
        return vehicle

    yield make
    failed = getattr(request.node, "rep_call", None) is not None and request.node.rep_call.failed
    for v in started:
        v.close()
        if failed:
            print(f"\nvtol-sitl instance {v.instance}: logs kept in {v.root}")
            for what in ("sim", "autopilot"):
                tail = v.proc.tail(what, 15)
                if tail:
                    print(f"--- {what} log (tail) ---\n{tail}")


@pytest.fixture
def sitl(sitl_factory) -> SitlVehicle:
    """A lockstep vehicle (as fast as possible) with a connected client; torn down after the test."""
    return sitl_factory()


def pytest_configure(config):
    # Our marker, registered so users' --strict-markers suites accept it.
    config.addinivalue_line("markers", "sitl: flies a real vtol-sitl vehicle (processes over MAVLink)")
    os.environ.setdefault("MAVLINK20", "1")
