"""The shell's one wiring and one command path, without sockets: the frame helper every altitude goes through,
SYS_STATUS built by field name, the inbound router (log, echo, addressing, the exception guard), the services
:func:`~autopilot.shell.services.build_services` registers (MAV_CMD_INJECT_FAILURE among them) and the vehicle
built on the same function."""

import math

import pytest

from autopilot.core.flight import FlightState, Severity
from autopilot.shell.config import VehicleConfig
from autopilot.shell.frames import (
    COMMAND_FRAMES,
    GLOBAL_TARGET_FRAMES,
    LOCAL_TARGET_FRAMES,
    FrameProblem,
    alt_above_home,
)
from autopilot.shell.inbound import Inbound
from autopilot.shell.services import Services
from autopilot.shell.telemetry import by_name
from autopilot.shell.vehicle import Vehicle
from autopilot.wire.dialect import MAV, codec

from .shell_rig import ACCEPTED, COMPID, DENIED, FIELD_AMSL_M, SYSID, UNSUPPORTED, Rig, of_type, statustexts, texts

pytestmark = pytest.mark.unit

F = MAV
NAN = math.nan
HOME = 488.0


# -- one helper for altitude above home ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "alt, frame, accepted, home, now, expect",
    [
        (5.0, F.MAV_FRAME_GLOBAL_RELATIVE_ALT, COMMAND_FRAMES, HOME, NAN, (5.0, FrameProblem.NONE)),
        (5.0, F.MAV_FRAME_LOCAL_NED, COMMAND_FRAMES, NAN, NAN, (5.0, FrameProblem.NONE)),
        (HOME + 4.0, F.MAV_FRAME_GLOBAL_INT, COMMAND_FRAMES, HOME, NAN, (4.0, FrameProblem.NONE)),
        (HOME + 4.0, F.MAV_FRAME_GLOBAL, GLOBAL_TARGET_FRAMES, NAN, NAN, (NAN, FrameProblem.NO_HOME)),
        (2.0, F.MAV_FRAME_LOCAL_OFFSET_NED, LOCAL_TARGET_FRAMES, NAN, 3.5, (5.5, FrameProblem.NONE)),
        (2.0, F.MAV_FRAME_LOCAL_OFFSET_NED, COMMAND_FRAMES, HOME, 3.5, (NAN, FrameProblem.UNSUPPORTED)),
        (2.0, F.MAV_FRAME_LOCAL_NED, GLOBAL_TARGET_FRAMES, HOME, NAN, (NAN, FrameProblem.UNSUPPORTED)),
        (NAN, F.MAV_FRAME_BODY_FRD, COMMAND_FRAMES, HOME, NAN, (NAN, FrameProblem.NOT_FINITE)),  # finite first
        (math.inf, F.MAV_FRAME_GLOBAL_RELATIVE_ALT, COMMAND_FRAMES, HOME, NAN, (NAN, FrameProblem.NOT_FINITE)),
    ],
)
def test_altitude_above_home_from_each_frame(alt, frame, accepted, home, now, expect):
    rel, problem = alt_above_home(alt, frame, accepted, home, now)
    assert problem is expect[1]
    assert (math.isnan(rel) and math.isnan(expect[0])) or rel == expect[0]


def test_takeoff_without_an_altitude_is_the_cores_default_whatever_the_frame():
    rig = Rig().armed()
    assert rig.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 0, 0, NAN, frame=MAV.MAV_FRAME_BODY_FRD) == (
        ACCEPTED,
        "",
    )
    assert rig.core.target_alt_m == rig.params["TKOFF_ALT"] and rig.core.state == FlightState.TAKEOFF


def test_takeoff_in_amsl_goes_through_the_one_conversion():
    rig = Rig().armed()
    rig.run_for(0.1)
    home = rig.core.home_amsl_m
    assert home == pytest.approx(FIELD_AMSL_M, abs=2.0)
    assert rig.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 0, 0, home + 2.5, frame=MAV.MAV_FRAME_GLOBAL) == (
        ACCEPTED,
        "",
    )
    assert rig.core.target_alt_m == pytest.approx(2.5)


# -- SYS_STATUS by field name ----------------------------------------------------------------------------------
def test_by_name_gives_pymavlinks_order_and_refuses_a_missing_or_unknown_field():
    cls = MAV.MAVLink_sys_status_message
    fields = {name: k + 1 for k, name in enumerate(cls.fieldnames)}
    mav_a, mav_b = codec(1), codec(1)
    assert cls(*by_name(cls, **fields)).pack(mav_a) == mav_b.sys_status_encode(**fields).pack(mav_b)
    missing = dict(fields)
    del missing["errors_count4"]
    with pytest.raises(KeyError, match="errors_count4"):
        by_name(cls, **missing)
    with pytest.raises(KeyError, match="errors_count5"):
        by_name(cls, **fields, errors_count5=0)


def test_sys_status_carries_the_loop_counters_in_their_fields():
    rig = Rig().ready()
    rig.stats.missed, rig.stats.dt_clamps, rig.stats.overruns = 3, 4, 5
    msg = rig.downlink.build("SYS_STATUS")
    assert (msg.errors_count1, msg.errors_count2, msg.errors_count3) == (3, 4, 5)
    assert msg.errors_count4 == rig.core.status().est_rejected
    # Every sensor present is enabled but the geofence: ArduCopter's defaults configure it (FENCE_TYPE 7) and leave
    # it off (FENCE_ENABLE 0), so it is present, healthy and not enabled.
    fence = MAV.MAV_SYS_STATUS_GEOFENCE
    assert msg.onboard_control_sensors_present & ~fence == msg.onboard_control_sensors_enabled
    assert msg.onboard_control_sensors_present & fence and msg.onboard_control_sensors_health & fence


# -- the inbound router ----------------------------------------------------------------------------------------
class FakeTlog:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, frame: bytes, vehicle_time_s: float | None = None) -> None:
        self.frames.append(bytes(frame))


def parsed(msg, mav):
    [m] = codec(0).parse_buffer(msg.pack(mav))
    return m


def router(rig, handlers, tlog=None):
    """An inbound router over the rig's outbox: the services' handlers, or the ones given."""
    return Inbound((SYSID, COMPID), handlers, rig.param_service.handle, rig.outbox, tlog, lambda: rig.core.time_s)


def test_router_logs_what_it_receives_but_never_a_signing_key():
    rig = Rig()
    tlog = FakeTlog()
    inbound = router(rig, rig.inbound.handlers, tlog)
    ping = parsed(rig.gcs_mav.ping_encode(1, 2, 0, 0), rig.gcs_mav)
    inbound.receive(ping, rig.a)
    key = parsed(rig.gcs_mav.setup_signing_encode(SYSID, COMPID, bytes(range(32)), 0), rig.gcs_mav)
    inbound.receive(key, rig.a)
    assert tlog.frames == [bytes(ping.get_msgbuf())]
    assert of_type(rig.a.take(), "PING") and rig.keys == [bytes(range(32))]


def test_router_drops_our_own_echo_and_messages_for_another_vehicle():
    rig = Rig()
    ours = codec(SYSID, COMPID)
    assert (
        rig.send(ours.command_long_encode(SYSID, COMPID, MAV.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0), mav=ours) == []
    )
    assert rig.command_long(MAV.MAV_CMD_NAV_LAND, target=(SYSID + 1, COMPID)) == []
    assert rig.command_long(MAV.MAV_CMD_NAV_LAND, target=(SYSID, COMPID + 1)) == []
    assert len(of_type(rig.command_long(MAV.MAV_CMD_NAV_LAND, target=(0, 0)), "COMMAND_ACK")) == 1


def test_a_failing_handler_is_reported_and_the_router_goes_on():
    rig = Rig()

    def broken(msg, reply):
        raise ZeroDivisionError

    inbound = router(rig, rig.inbound.handlers | {"PING": broken})
    inbound.receive(parsed(rig.gcs_mav.ping_encode(1, 2, 0, 0), rig.gcs_mav), rig.a)
    assert statustexts(rig.a.take()) == [(Severity.ERROR, "GCS msg PING: ZeroDivisionError")]
    inbound.receive(parsed(rig.gcs_mav.timesync_encode(0, 5), rig.gcs_mav), rig.a)
    assert of_type(rig.a.take(), "TIMESYNC")


def test_set_mode_broadcast_is_no_mode_change():
    rig = Rig().ready()
    got = rig.send(rig.gcs_mav.set_mode_encode(0, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 2))
    assert got == [] and rig.core.mode != 2


# -- what build_services registers -----------------------------------------------------------------------------
def test_inject_failure_is_served_disabled_until_sim_fail_en():
    rig = Rig()
    baro, off = MAV.FAILURE_UNIT_SENSOR_BARO, 1
    got = rig.command_long(MAV.MAV_CMD_INJECT_FAILURE, baro, off)
    assert [a.result for a in of_type(got, "COMMAND_ACK")] == [DENIED]
    assert texts(got) == ["inject failure: disabled (SIM_FAIL_EN 0)"] and rig.failures == []
    rig.params.set("SIM_FAIL_EN", 1)
    got = rig.command_long(MAV.MAV_CMD_INJECT_FAILURE, baro, off)
    assert [a.result for a in of_type(got, "COMMAND_ACK")] == [ACCEPTED]
    assert texts(got) == ["Failure injected: baro off"] and rig.failures == [(baro, off)]
    got = rig.command_long(MAV.MAV_CMD_INJECT_FAILURE, MAV.FAILURE_UNIT_SYSTEM_MOTOR, off)
    assert [a.result for a in of_type(got, "COMMAND_ACK")] == [UNSUPPORTED]


def test_param_writes_of_the_model_are_refused_while_armed_in_the_rig_too():
    rig = Rig().armed()
    got = rig.send(rig.gcs_mav.param_set_encode(SYSID, COMPID, b"VEH_MASS", 2.0, MAV.MAV_PARAM_TYPE_REAL32))
    assert texts(got) == ["refused: VEH_MASS can only change while disarmed"]
    assert rig.params["VEH_MASS"] != 2.0


def test_the_vehicle_is_built_on_the_same_services(tmp_path):
    v = Vehicle(VehicleConfig(sysid=7, sim_port=9, gcs=[], log_dir=None, state_dir=tmp_path / "state"))
    try:
        assert isinstance(v.services, Services)
        assert v.peers.on_message == v.services.inbound.receive
        assert v.peers.links is v.services.outbox.links and v.peers.streams is v.services.streams
        assert MAV.MAV_CMD_INJECT_FAILURE in v.services.commands.table
    finally:
        v.close()
