"""The mode table has one source (the core's ``Mode``): the CLI's ``--script`` names and the command handler's
refusal text derive from it, and the ground-station tools' copy (they may not import the autopilot) is held equal
to it here. Parameters that share a name with ArduCopter carry ArduCopter's unit, default and meaning."""

import pytest

from autopilot.core.failsafes import GCS_FS_MODES
from autopilot.core.mode_table import ARDUCOPTER_MODES
from autopilot.core.modes import MODE_CLASSES
from autopilot.core.params import SPECS, ParamSet
from autopilot.core.records import Mode
from autopilot.shell.cli import SCRIPT_MODES, parse_script
from autopilot.shell.commands import MODE_LIST
from autopilot.wire.dialect import MAV
from gcs_scripts.state import MODE_NAMES, MODES

pytestmark = pytest.mark.unit

# ArduCopter's numbers (ArduCopter/mode.h Mode::Number), typed in here on purpose: a second, independent copy.
ARDUCOPTER = {"ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9, "BRAKE": 17}


# The core's modes ArduCopter has (TAKEOFF and OFFBOARD are PX4's only, in its table alone).
ARDUCOPTER_CORE = [m for m in Mode if m not in (Mode.TAKEOFF, Mode.OFFBOARD)]


def test_the_core_modes_are_arducopters_numbers():
    assert {m.name: int(m) for m in ARDUCOPTER_CORE} == ARDUCOPTER


def test_gcs_scripts_copy_equals_the_core_table():
    assert MODES == {m.name: int(m) for m in ARDUCOPTER_CORE}
    assert MODE_NAMES == {int(m): m.name for m in ARDUCOPTER_CORE}


def test_script_modes_and_refusal_text_derive_from_the_core_table():
    assert SCRIPT_MODES == {m.name: int(m) for m in ARDUCOPTER_CORE}
    assert MODE_LIST == ", ".join(f"{name} {number}" for name, number in ARDUCOPTER.items())
    ((t, cmd),) = parse_script("mode:brake@1.5", 1)
    assert (t, cmd.command, cmd.p[:2]) == (1.5, MAV.MAV_CMD_DO_SET_MODE, (1.0, 17.0))


def test_not_armable_modes_are_arducopters():
    not_armable = {mode for mode, cls in MODE_CLASSES.items() if not cls.allows_arming}
    assert not_armable == {Mode.LAND, Mode.RTL, Mode.BRAKE, Mode.AUTO}  # mode.h allows_arming() false


def test_the_arducopter_table_lists_every_mode_class_by_its_number_and_name():
    assert {e.name: e.number for e in ARDUCOPTER_MODES.entries} == ARDUCOPTER
    assert sorted(MODE_CLASSES) == sorted(e.mode for e in ARDUCOPTER_MODES.entries)
    assert all(MODE_CLASSES[mode].mode == mode for mode in MODE_CLASSES)


# name -> (unit, default, min, max) as ArduCopter 4.6 declares them (ArduCopter/Parameters.cpp @Param blocks,
# AP_Motors MOT_SPIN_ARM). Where the range differs from ArduCopter's, the comment says why.
ARDUCOPTER_PARAMS = {
    "LAND_SPEED": ("cm/s", 50, 30, 95),  # ArduCopter's unit and minimum; 95 at most: a touchdown under 1 m/s
    "RTL_ALT": ("cm", 1500, 0, 300000),  # ArduCopter's range starts at 200; 0 here: return at the current altitude
    "RTL_LOIT_TIME": ("ms", 5000, 0, 60000),
    "DISARM_DELAY": ("s", 10, 0, 127),
    "MOT_SPIN_ARM": ("", 0.1, 0.0, 0.2),
    "FS_GCS_ENABLE": ("", 0, 0, 7),
    "FS_GCS_TIMEOUT": ("s", 5, 1, 120),  # ArduCopter's range starts at 2; 1 s keeps the SITL tests short
}


@pytest.mark.parametrize("name", sorted(ARDUCOPTER_PARAMS))
def test_parameters_named_as_arducopters_have_its_unit_and_default(name):
    spec = SPECS[name]
    assert (spec.unit, spec.default, spec.min, spec.max) == ARDUCOPTER_PARAMS[name]


def test_every_fs_gcs_enable_value_maps_to_a_mode():
    spec = SPECS["FS_GCS_ENABLE"]
    assert sorted(GCS_FS_MODES) == list(range(1, int(spec.max) + 1))
    assert (GCS_FS_MODES[1], GCS_FS_MODES[5], GCS_FS_MODES[7]) == (Mode.RTL, Mode.LAND, Mode.BRAKE)
    ok, reason = ParamSet().set("FS_GCS_ENABLE", 8)
    assert not ok and "outside [0, 7]" in reason


def test_land_speed_in_metres_per_second_is_refused():
    ok, reason = ParamSet().set("LAND_SPEED", 0.5)  # the old m/s value: far below ArduCopter's 30 cm/s
    assert not ok and reason == "LAND_SPEED: 0 outside [30, 95] cm/s"
