import pytest

from sim_bridge.sitl.pytest_plugin import SitlVehicle, claim_instance


@pytest.fixture(scope="module")
def shared_vehicle(tmp_path_factory):
    """One lockstep vehicle for a module whose tests run in order against it (saves process starts)."""
    instance, lock = claim_instance()
    v = SitlVehicle(instance, lock, tmp_path_factory.mktemp(f"vehicle-{instance}"))
    yield v
    v.close()
