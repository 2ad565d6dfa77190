"""gcs_scripts talks MAVLink only and imports no autopilot, so it keeps copies of a few vehicle facts: the same
values as the autopilot's."""

from autopilot.core.model import GRAVITY_MPS2
from autopilot.core.params import SPECS
from gcs_scripts import logread


def test_gravity_is_the_models():
    assert logread.G_MPS2 == GRAVITY_MPS2


def test_default_params_are_the_tables():
    for name, value in logread.DEFAULT_PARAMS.items():
        assert value == SPECS[name].default, name
