"""The two identities (``--identity arducopter|generic``) without sockets: the command line, HEARTBEAT's autopilot
and system_status rule through a whole flight, and AUTOPILOT_VERSION, each read back from the shell rig's fake
links as a ground station parses them.

QGroundControl's "flying" is armed and system_status ACTIVE, CRITICAL or EMERGENCY: under ArduCopter that must be
true in the air and false on the ground (armed or not), so QGC offers Takeoff on the ground and Land in the air.
"""

from __future__ import annotations

import pytest

from autopilot import __version__
from autopilot.core.errors import ConfigError
from autopilot.core.flight import FlightState, Mode
from autopilot.shell import cli
from autopilot.shell.config import VehicleConfig
from autopilot.shell.identity import PRODUCT_ID, VENDOR_ID, Identity, capabilities, parse_identity
from autopilot.shell.telemetry import Builder, system_status
from autopilot.wire.dialect import MAV

from .shell_rig import ACCEPTED, SYSID, Rig, of_type

pytestmark = pytest.mark.unit

BOOT, STANDBY, ACTIVE = MAV.MAV_STATE_BOOT, MAV.MAV_STATE_STANDBY, MAV.MAV_STATE_ACTIVE
CRITICAL = MAV.MAV_STATE_CRITICAL
QGC_FLYING = (ACTIVE, CRITICAL, MAV.MAV_STATE_EMERGENCY)
ARDUCOPTER, GENERIC = Identity.ARDUCOPTER, Identity.GENERIC


def rig_as(identity: Identity) -> Rig:
    """The shell rig with the downlink's builder made for ``identity`` (vehicle.py builds it from the config)."""
    rig = Rig()
    rig.downlink.builder = Builder(SYSID, identity, capabilities(identity), unix_time=lambda: 1.7e9)
    return rig


def heartbeat(rig: Rig):
    """The HEARTBEAT the scheduler's heartbeat task sends now, as every link receives it."""
    for link in rig.links:
        link.take()
    rig.downlink.heartbeat()
    [hb] = of_type(rig.a.take(), "HEARTBEAT")
    assert [m.to_dict() for m in of_type(rig.b.take(), "HEARTBEAT")] == [hb.to_dict()]
    return hb


def qgc_flying(hb) -> bool:
    return bool(hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED) and hb.system_status in QGC_FLYING


# -- the command line ----------------------------------------------------------------------------------
def test_identity_defaults_to_arducopter():
    assert cli.config_from_args([]).identity is ARDUCOPTER
    assert VehicleConfig().identity is ARDUCOPTER


@pytest.mark.parametrize(
    "argv, identity",
    [
        (["--identity", "generic"], GENERIC),
        (["--identity=generic"], GENERIC),
        (["--identity", "ArduCopter"], ARDUCOPTER),
        (["--identity", " GENERIC "], GENERIC),
    ],
)
def test_identity_parsed(argv, identity):
    assert cli.config_from_args(argv).identity is identity


@pytest.mark.parametrize("bad", ["px5", "", "ardupilot", "arducopter2"])
def test_bad_identity_is_a_one_line_error_and_exit_2(bad, capsys):
    with pytest.raises(ConfigError, match=r"^--identity .*: use arducopter or generic or px4$"):
        parse_identity(bad)
    assert cli.main(["--identity", bad]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("vtol-autopilot: --identity ") and "Traceback" not in err


# -- HEARTBEAT -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("identity, autopilot", [(ARDUCOPTER, 3), (GENERIC, 0)])
def test_heartbeat_fields(identity, autopilot):
    assert identity.mav_autopilot == autopilot
    rig = rig_as(identity).ready()
    hb = heartbeat(rig)
    # QUADROTOR in both: QGC gives every MAV_TYPE_VTOL_* its ArduPlane plugin, whose modes differ.
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.mavlink_version) == (MAV.MAV_TYPE_QUADROTOR, autopilot, 4, 3)
    assert hb.get_srcSystem() == SYSID and hb.get_srcComponent() == MAV.MAV_COMP_ID_AUTOPILOT1
    assert hb.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED
    rig.core.arm()
    assert heartbeat(rig).base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED


def flight_statuses(identity: Identity) -> dict[str, tuple[int, bool]]:
    """(system_status, QGC's "flying") at each stage of a flight: boot, ready, armed on the ground, takeoff, in
    the air, a failsafe in the air, landing, landed (auto-disarmed)."""
    rig = rig_as(identity)
    seen: dict[str, tuple[int, bool]] = {}

    def at(stage: str) -> None:
        hb = heartbeat(rig)
        seen[stage] = (hb.system_status, qgc_flying(hb))

    at("boot")
    rig.ready()
    at("disarmed")
    assert rig.core.arm().ok
    at("armed on the ground")
    assert rig.core.takeoff(3.0).ok and rig.core.state == FlightState.TAKEOFF
    rig.run_for(0.5)
    at("takeoff")
    assert rig.loop.run_until(lambda o: o.state == FlightState.IN_AIR, 20.0)
    at("in the air")
    rig.core.gcs_lost(5)  # GCS heartbeats lost, FS_GCS_ENABLE 5: land (ArduCopter's value)
    assert rig.core.mode == Mode.LAND and rig.core.state == FlightState.LANDING
    at("failsafe")
    rig.core.gcs_regained()
    at("landing")
    assert rig.loop.run_until(lambda o: not o.armed, 60.0)
    at("landed")
    return seen


def test_system_status_arducopter_standby_on_the_ground_active_in_the_air():
    assert flight_statuses(ARDUCOPTER) == {
        "boot": (BOOT, False),
        "disarmed": (STANDBY, False),
        "armed on the ground": (STANDBY, False),  # today's generic rule says ACTIVE: QGC would hide Takeoff
        "takeoff": (ACTIVE, True),
        "in the air": (ACTIVE, True),
        "failsafe": (CRITICAL, True),
        "landing": (ACTIVE, True),
        "landed": (STANDBY, False),
    }


def test_system_status_generic_keeps_active_whenever_armed():
    assert flight_statuses(GENERIC) == {
        "boot": (BOOT, False),
        "disarmed": (STANDBY, False),
        "armed on the ground": (ACTIVE, True),
        "takeoff": (ACTIVE, True),
        "in the air": (ACTIVE, True),
        "failsafe": (CRITICAL, True),
        "landing": (ACTIVE, True),
        "landed": (STANDBY, False),
    }


def test_system_status_critical_in_a_failsafe_on_the_ground_too():
    for identity in Identity:
        rig = rig_as(identity).ready()
        rig.core.gcs_lost(1)
        assert system_status(rig.snapshot().out, identity) == CRITICAL
        assert heartbeat(rig).system_status == CRITICAL


# -- AUTOPILOT_VERSION ---------------------------------------------------------------------------------
def autopilot_version(rig: Rig):
    assert rig.command(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION, link=rig.a) == (ACCEPTED, "")
    [version] = of_type(rig.a.take(), "AUTOPILOT_VERSION")
    return version


SERVED = (
    MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)


def test_autopilot_version_arducopter():
    v = autopilot_version(rig_as(ARDUCOPTER))
    # PARAM_FLOAT as ArduPilot sets it, and its common.xml successor C_CAST; never BYTEWISE (every value is REAL32).
    encoding = MAV.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert v.capabilities == SERVED | encoding
    assert not v.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not v.capabilities & (MAV.MAV_PROTOCOL_CAPABILITY_FTP | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
    major, minor, patch = (int(x) for x in __version__.split(".")[:3])
    fw = v.flight_sw_version
    assert (fw >> 24, (fw >> 16) & 0xFF, (fw >> 8) & 0xFF) == (major, minor, patch)
    assert fw & 0xFF == MAV.FIRMWARE_VERSION_TYPE_DEV  # OFFICIAL would make QGC look online for a newer release
    assert (v.vendor_id, v.product_id) == (VENDOR_ID, PRODUCT_ID) != (0, 0)
    assert v.uid == 0x5654_4F4C_0000_0000 | SYSID


def test_autopilot_version_generic_as_before():
    v = autopilot_version(rig_as(GENERIC))
    assert v.capabilities == SERVED | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert v.flight_sw_version & 0xFF == MAV.FIRMWARE_VERSION_TYPE_OFFICIAL
    assert (v.vendor_id, v.product_id, v.uid) == (0, 0, 0x5654_4F4C_0000_0000 | SYSID)


def test_the_default_rig_is_arducopter():
    v = autopilot_version(Rig())
    assert v.flight_sw_version & 0xFF == MAV.FIRMWARE_VERSION_TYPE_DEV
    assert heartbeat(Rig()).autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA


@pytest.mark.parametrize("identity", list(Identity))
def test_capabilities_follow_the_services_served(identity):
    base = capabilities(identity)
    ftp, mission = MAV.MAV_PROTOCOL_CAPABILITY_FTP, MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    if identity in (Identity.ARDUCOPTER, Identity.PX4):  # as ArduCopter and PX4: the float items too
        mission |= MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    assert not base & (ftp | mission)
    assert capabilities(identity, ftp=True) == base | ftp
    assert capabilities(identity, mission=True) == base | mission
    # What the composition root gives the Builder is what goes out.
    rig = Rig()
    rig.downlink.builder = Builder(SYSID, identity, capabilities(identity, ftp=True, mission=True))
    assert autopilot_version(rig).capabilities == base | ftp | mission
