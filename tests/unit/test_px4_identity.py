"""``--identity px4`` without sockets: HEARTBEAT and AUTOPILOT_VERSION as PX4 fills them, PX4's custom modes both
ways, and PX4's behaviour where it differs from ArduCopter's (NAV_TAKEOFF in any mode and before arming, Takeoff
then Hold, a mission from the ground without a takeoff item, DO_REPOSITION's change of mode, Offboard and its loss),
each judged on the simulated vehicle's altitude."""

from __future__ import annotations

import math

import pytest

from autopilot.core.mission import Cmd, Frame, Mission, MissionItem
from autopilot.core.mode_table import ARDUCOPTER_MODES, PX4_MODES, px4_custom_mode
from autopilot.core.params_px4 import PX4_PARAMS
from autopilot.core.records import FlightState, Mode
from autopilot.shell.identity import Identity
from autopilot.shell.param_names import int32_bytewise, int32_of
from autopilot.wire.dialect import MAV

from .mission_rig import items_of, upload
from .shell_rig import ACCEPTED, FIELD_AMSL_M, SYSID, Rig, of_type

pytestmark = pytest.mark.unit

# px4_custom_mode.h typed in again on purpose: main mode in byte 2, sub mode in byte 3.
HOLD, POSITION, MISSION, TAKEOFF, OFFBOARD = 0x03040000, 0x00030000, 0x04040000, 0x02040000, 0x00060000
DENIED = MAV.MAV_RESULT_DENIED


def px4() -> Rig:
    return Rig(identity=Identity.PX4).ready()


def heartbeat(rig: Rig):
    rig.a.take()
    rig.downlink.heartbeat()
    [hb] = of_type(rig.a.take(), "HEARTBEAT")
    return hb


def fly_until(rig: Rig, pred, vehicle_s: float) -> None:
    assert rig.loop.run_until(pred, vehicle_s), (rig.core.mode, rig.core.state, rig.loop.plant.alt_m)


def test_px4_custom_mode_packs_main_and_sub_mode_as_px4():
    assert px4_custom_mode(4, 3) == HOLD and px4_custom_mode(3) == POSITION and px4_custom_mode(6) == OFFBOARD
    assert {e.name for e in PX4_MODES.entries} == {
        "Altitude", "Position", "Hold", "Takeoff", "Land", "Return", "Mission", "Offboard"
    }  # fmt: skip
    assert PX4_MODES.number_of(Mode.BRAKE) == HOLD and PX4_MODES.mode_of(HOLD) == Mode.GUIDED  # no BRAKE in PX4
    assert Mode.TAKEOFF not in ARDUCOPTER_MODES and Mode.OFFBOARD not in ARDUCOPTER_MODES


def test_heartbeat_and_autopilot_version_as_px4():
    rig = px4()
    hb = heartbeat(rig)
    assert (hb.autopilot, hb.type, hb.custom_mode, hb.system_status) == (
        MAV.MAV_AUTOPILOT_PX4, MAV.MAV_TYPE_QUADROTOR, HOLD, MAV.MAV_STATE_STANDBY
    )  # fmt: skip
    assert rig.core.arm().ok
    assert heartbeat(rig).system_status == MAV.MAV_STATE_ACTIVE  # PX4: ACTIVE whenever armed
    got = rig.command_long(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    [v] = of_type(got, "AUTOPILOT_VERSION")
    assert v.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not v.capabilities & (
        MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    )
    sw = v.flight_sw_version
    assert (sw >> 24, (sw >> 16) & 0xFF, (sw >> 8) & 0xFF, sw & 0xFF) == (1, 15, 0, MAV.FIRMWARE_VERSION_TYPE_DEV)


def test_do_set_mode_takes_main_and_sub_mode_in_param2_and_param3():
    rig = px4()
    flag = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert rig.command(MAV.MAV_CMD_DO_SET_MODE, flag, 3, 0) == (ACCEPTED, "")
    assert rig.core.mode == Mode.LOITER and heartbeat(rig).custom_mode == POSITION
    rig.send(rig.gcs_mav.set_mode_encode(1, flag, HOLD))  # SET_MODE: the packed custom_mode, as QGC sends it
    assert rig.core.mode == Mode.GUIDED
    result, reason = rig.command(MAV.MAV_CMD_DO_SET_MODE, flag, 4, 9)  # AUTO.PRECLAND: not on this vehicle
    assert result == DENIED and "Hold 50593792" in reason


def test_qgc_takeoff_then_arm_climbs_to_the_amsl_altitude_then_holds():
    rig = px4()
    amsl = rig.core.home_amsl_m + 6.0
    nan = math.nan
    assert rig.command(MAV.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, nan, nan, nan, amsl) == (ACCEPTED, "")  # disarmed
    assert rig.core.mode == Mode.TAKEOFF and rig.core.state == FlightState.ON_GROUND
    assert rig.core.arm().ok
    fly_until(rig, lambda o: o.mode == Mode.GUIDED, 30.0)
    assert abs(rig.loop.plant.alt_m - 6.0) < 0.5 and heartbeat(rig).custom_mode == HOLD


def test_mavsdk_arm_then_takeoff_flies_tkoff_alt_and_arducopter_still_needs_guided():
    rig = px4()
    assert rig.core.arm().ok
    assert rig.command(MAV.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7) == (ACCEPTED, "")
    fly_until(rig, lambda o: o.mode == Mode.GUIDED and o.state == FlightState.IN_AIR, 30.0)
    assert abs(rig.loop.plant.alt_m - rig.params["TKOFF_ALT"]) < 0.5
    ardu = Rig().ready()
    assert ardu.core.set_mode(int(Mode.LOITER)).ok and ardu.core.arm().ok
    result, reason = ardu.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
    assert result == DENIED and reason == "Takeoff: needs GUIDED, mode is LOITER"


def two_waypoints() -> Mission:
    items = [MissionItem(0, Frame.GLOBAL_INT, Cmd.NAV_WAYPOINT)]
    items += [MissionItem(n, Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.NAV_WAYPOINT, z=z) for n, z in ((1, 8.0), (2, 4.0))]
    mission, check = Mission.checked(items, 120.0)
    assert mission is not None, check.reason
    return mission


@pytest.mark.parametrize("arm_first", [True, False])  # MAVSDK: arm, then Mission; QGC: Mission, then arm
def test_a_mission_without_takeoff_item_takes_off_to_its_first_altitude(arm_first):
    rig = px4()
    assert rig.core.set_mission(two_waypoints()).ok
    if arm_first:
        assert rig.core.arm().ok
    assert rig.core.set_mode(MISSION).ok
    if not arm_first:
        assert rig.core.arm().ok
    fly_until(rig, lambda o: o.state == FlightState.IN_AIR, 20.0)
    fly_until(rig, lambda o: o.mission is not None and o.mission.seq == 2, 30.0)
    assert rig.loop.plant.alt_m > 7.5
    ardu = Rig().ready()  # ArduCopter refuses it, as before
    assert ardu.core.set_mission(two_waypoints()).ok and ardu.core.arm().ok
    assert ardu.core.set_mode(int(Mode.AUTO)).reason == "Auto: Missing Takeoff Cmd"


def test_reposition_switches_to_hold_and_changes_altitude_and_pause_stops():
    rig = px4()
    assert rig.core.arm().ok and rig.core.takeoff(5.0).ok
    fly_until(rig, lambda o: o.mode == Mode.GUIDED and o.state == FlightState.IN_AIR, 30.0)
    assert rig.core.set_mode(POSITION).ok
    amsl = FIELD_AMSL_M + 12.0
    frame = MAV.MAV_FRAME_GLOBAL_INT
    assert rig.command(MAV.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, 0, 0, amsl, frame=frame) == (ACCEPTED, "")
    assert rig.core.mode == Mode.GUIDED
    fly_until(rig, lambda o: rig.loop.plant.alt_m > 9.0, 20.0)
    nan = math.nan
    assert rig.command(MAV.MAV_CMD_DO_REPOSITION, -1, 1, 0, nan, nan, nan, nan) == (ACCEPTED, "")  # QGC's Pause
    assert rig.core.mode == Mode.BRAKE and heartbeat(rig).custom_mode == HOLD
    rig.run_for(8.0)
    assert 9.0 < rig.loop.plant.alt_m < 12.0


def test_offboard_needs_setpoints_climbs_from_the_ground_and_its_loss_flies_position():
    rig = px4()
    assert rig.core.arm().ok
    assert rig.core.set_mode(OFFBOARD).reason.startswith("Offboard: no setpoints")
    rig.core.offboard(None, 0.0)
    assert rig.core.set_mode(OFFBOARD).ok
    rig.run_for(1.0)
    assert rig.core.state == FlightState.ON_GROUND  # no climb asked
    rig.core.offboard(None, 2.0)
    rig.run_for(4.0)
    assert rig.core.state == FlightState.IN_AIR and rig.loop.plant.alt_m > 5.0
    rig.core.offboard(None, 0.0)
    rig.run_for(2.0)
    held = rig.loop.plant.alt_m
    rig.run_for(2.0)
    assert abs(rig.loop.plant.alt_m - held) < 0.3
    rig.core.offboard(None, None, lost_action=0)
    assert rig.core.mode == Mode.LOITER


# -- parameters ------------------------------------------------------------------------------------------
def param_values(rig: Rig) -> dict:
    rig.send(rig.gcs_mav.param_request_list_encode(SYSID, 1))
    out = []
    for _ in range(20):
        rig.services.param_service.poll()
        out += of_type(rig.a.take(), "PARAM_VALUE")
    return {m.param_id: m for m in out}


def test_px4_names_types_and_bytewise_int32_on_the_wire():
    rig = px4()
    got = param_values(rig)
    assert len(got) == got["MIS_TAKEOFF_ALT"].param_count
    assert "TKOFF_ALT" not in got and "FS_GCS_ENABLE" not in got and "ALT_KP" in got  # PX4's name where PX4 has it
    land = got["MPC_LAND_SPEED"]
    assert land.param_type == MAV.MAV_PARAM_TYPE_REAL32 and land.param_value == pytest.approx(0.5)  # 50 cm/s
    fail = got["SYS_FAILURE_EN"]
    assert fail.param_type == MAV.MAV_PARAM_TYPE_INT32 and int32_of(fail.param_value) == 0
    assert int32_of(got["COM_DL_LOSS_T"].param_value) == 5 and got["ALT_DOB_EN"].param_type == MAV.MAV_PARAM_TYPE_INT32
    # MAVSDK's set_param_int("SYS_FAILURE_EN", 1): INT32, byte-wise; the echo carries the same bytes.
    [echo] = of_type(rig.send(rig.gcs_mav.param_set_encode(SYSID, 1, b"SYS_FAILURE_EN", int32_bytewise(1), 6)),
                     "PARAM_VALUE")  # fmt: skip
    assert int32_of(echo.param_value) == 1 and rig.params["SIM_FAIL_EN"] == 1.0
    rig.send(rig.gcs_mav.param_set_encode(SYSID, 1, b"MPC_LAND_SPEED", 0.8, 9))
    rig.send(rig.gcs_mav.param_set_encode(SYSID, 1, b"NAV_DLL_ACT", int32_bytewise(3), 6))  # Land
    assert rig.params["LAND_SPEED"] == 80.0 and rig.params["FS_GCS_ENABLE"] == 5.0  # the same settings, core names
    rig.send(rig.gcs_mav.param_set_encode(SYSID, 1, b"NAV_DLL_ACT", int32_bytewise(6), 6))  # Lockdown: none here
    assert rig.params["FS_GCS_ENABLE"] == 5.0


def test_arducopter_serves_the_core_names_all_real32():
    got = param_values(Rig().ready())
    assert "TKOFF_ALT" in got and "MIS_TAKEOFF_ALT" not in got
    assert {m.param_type for m in got.values()} == {MAV.MAV_PARAM_TYPE_REAL32}
    assert {p.core for p in PX4_PARAMS} <= set(got)


def test_offboard_stream_from_set_position_target_and_its_loss_on_wall_time():
    rig = px4()
    offboard = rig.services.offboard
    assert offboard is not None and Rig().services.offboard is None  # PX4's alone
    frame, vel_only = MAV.MAV_FRAME_LOCAL_NED, 0b0000_1111_1100_0111  # MAVSDK's set_velocity_ned: x, y, z ignored

    def velocity(vz: float, vx: float = 0.0) -> None:
        rig.send(rig.gcs_mav.set_position_target_local_ned_encode(0, SYSID, 1, frame, vel_only, 0, 0, 0, vx, 0, vz,
                                                                  0, 0, 0, 0, 0))  # fmt: skip

    assert rig.core.arm().ok
    velocity(0.0)
    assert rig.command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6) == (ACCEPTED, "")
    velocity(-2.0)  # up 2 m/s
    rig.run_for(4.0)
    assert rig.core.state == FlightState.IN_AIR and rig.loop.plant.alt_m > 5.0
    velocity(0.0, vx=2.0)  # north: ignored, the altitude holds
    rig.run_for(2.0)
    held = rig.loop.plant.alt_m
    rig.run_for(2.0)
    assert abs(rig.loop.plant.alt_m - held) < 0.3
    rig.wall_s += rig.params["OFB_LOSS_T"] * 0.9
    offboard.check_link()
    assert rig.core.mode == Mode.OFFBOARD
    rig.wall_s += rig.params["OFB_LOSS_T"] * 0.2
    offboard.check_link()
    assert rig.core.mode == Mode.LOITER  # OFB_LOSS_ACT 0: Position


# -- missions: PX4's numbering (no home item) ------------------------------------------------------------------
def test_a_px4_plan_is_numbered_from_its_first_item_both_ways():
    rig = px4()
    # PX4's plan: seq 0 the takeoff, 1 a waypoint, 2 a jump back to item 1 once, 3 land (no home item)
    specs = ((Cmd.NAV_TAKEOFF, 5.0, 0.0), (Cmd.NAV_WAYPOINT, 8.0, 0.0), (Cmd.DO_JUMP, 0.0, 1.0, 1.0),
             (Cmd.NAV_LAND, 0.0, 0.0))  # fmt: skip
    plan = [(k - 1, *rest) for k, *rest in items_of(specs)[1:]]
    got = upload(rig, plan)
    assert [m.seq for m in of_type(got, "MISSION_REQUEST_INT")] == [0, 1, 2, 3]  # home is not asked for
    [ack] = of_type(got, "MISSION_ACK")
    assert ack.type == MAV.MAV_MISSION_ACCEPTED
    core_items = rig.core.mission.items
    assert [it.command for it in core_items[1:]] == [it[2] for it in plan] and core_items[3].param1 == 2.0
    [count] = of_type(rig.send(rig.gcs_mav.mission_request_list_encode(SYSID, 1, 0)), "MISSION_COUNT")
    assert count.count == 4
    [first] = rig.send(rig.gcs_mav.mission_request_int_encode(SYSID, 1, 0, 0))
    [jump] = rig.send(rig.gcs_mav.mission_request_int_encode(SYSID, 1, 2, 0))
    assert (first.seq, first.command, jump.param1) == (0, Cmd.NAV_TAKEOFF, 1.0)  # as uploaded
    assert rig.core.arm().ok and rig.core.set_mode(MISSION).ok
    rig.a.take()
    rig.downlink.send_to_all("MISSION_CURRENT")
    [current] = of_type(rig.a.take(), "MISSION_CURRENT")
    assert (current.seq, current.total) == (0, 4)  # flying the plan's item 0, the takeoff
    rig.core.drain_events()
    fly_until(rig, lambda o: o.state == FlightState.LANDING, 40.0)  # the plan's item 3, after the jump
    texts = [t for _, t in rig.core.drain_events()]
    assert texts.count("Mission: 2 NAV_WAYPOINT") == 2 and rig.loop.plant.alt_m > 7.0, texts
