"""Third-party ground stations fly missions on one vehicle, in turn: MAVProxy (``wp load``, ``wp list``,
``mode AUTO``), MAVSDK-Python's ``mission_raw`` and its high-level ``mission`` plugin, and QGroundControl's Start
Mission played message for message; then AUTO from the ground without a takeoff item is refused with a reason.

Every flight is checked on the autopilot's tlog (:mod:`.mission_helpers`): each item reached within WP_ALT_ACC
(the vehicle's parameter, read from it) on the estimate, each hold within a tick, landed and disarmed at the end.
A pymavlink watcher on the vehicle's TCP port follows the flights on vehicle time. The vehicle runs paced
(``SPEED``): the clients' own timeouts are wall time.
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest

from gcs_scripts.client import VehicleClient
from gcs_scripts.mission_files import read_mission, renumber
from sim_bridge.sitl.pytest_plugin import SitlVehicle, claim_instance

from .helpers import CLIENT_SPEED, before_cleanup, read_meanwhile, start_mavsdk_server, stop_process
from .mission_helpers import EXAMPLES, TICK_S, check_flight, flight_rows, landed_and_disarmed
from .test_mavproxy import start_mavproxy
from .test_mavsdk import first, import_mavsdk
from .test_qgc_arducopter import GUIDED, Qgc
from .test_qgc_sequence import mavlink

pytestmark = pytest.mark.clients

# Half the clients' pace: the watcher parses the tick-rate estimate stream in the test's process beside the client
# under test, and at the full pace on a loaded machine it falls behind and holds the clock.
SPEED = CLIENT_SPEED / 2
SIX = EXAMPLES / "six_items"
SIX_REACHED = [1, 2, 3, 4, 5]  # takeoff, waypoint, loiter, change altitude, waypoint; the LAND (6) optional
FLIGHT_WALL_S = 120.0
# the frames' _INT twins (MAVSDK's importers give MISSION_ITEM_INT frames)
INT_FRAME = {mavlink.MAV_FRAME_GLOBAL: mavlink.MAV_FRAME_GLOBAL_INT}
INT_FRAME[mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT] = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    instance, lock = claim_instance()
    v = SitlVehicle(instance, lock, tmp_path_factory.mktemp(f"mission-vehicle-{instance}"), connect=False, speed=SPEED)
    yield v
    v.close()


@pytest.fixture(scope="module")
def watcher(vehicle):
    """A pymavlink client on TCP; it asks for the estimate at the tick rate, so the tlog holds the estimate of the
    very tick each item was reached in."""
    client = VehicleClient(vehicle.urls["tcp"], timeout_s=30.0).connect()
    client.set_message_rate(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1.0 / TICK_S)
    yield client
    client.close()


@pytest.fixture(scope="module")
def acc_m(watcher) -> float:
    return watcher.param_get("WP_ALT_ACC")


def start_time(watcher: VehicleClient) -> float:
    watcher.catch_up()
    watcher.wait_ready(vehicle_s=30.0)
    return watcher.state.time_s


# -- MAVProxy -----------------------------------------------------------------------------------------------
def test_mavproxy_wp_load_list_and_auto(vehicle, watcher, acc_m, tmp_path):
    items = read_mission(SIX.with_suffix(".waypoints")).items
    mp = start_mavproxy(vehicle, tmp_path)
    try:
        mp.expect(r"Detected vehicle (\d+):1", 60, what="vehicle detection")
        mp.expect(r"Received (\d+) parameters", 60, what="parameter download")
        since = start_time(watcher)
        with read_meanwhile(watcher):
            fly_mavproxy(mp, items)
        landed_and_disarmed(watcher)
    finally:
        mp.close()
    summary = check_flight(flight_rows(vehicle, watcher, since), SIX_REACHED, acc_m, optional=(6,))
    assert "Traceback" not in before_cleanup(mp.output()), mp.tail()
    print(f"\nMAVProxy mission: {summary}")


def fly_mavproxy(mp, items) -> None:
    """``wp load``, ``wp list``, arm, ``mode AUTO``, to MAVProxy's and the vehicle's "Mission complete"."""
    mark = mp.send(f"wp load {SIX.with_suffix('.waypoints')}")
    mp.expect(rf"Loaded {len(items)} waypoints from", 20, mark)
    mp.expect(rf"Sent all {len(items)} waypoints", 30, mark)
    mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 20, mark)
    mark = mp.send("wp list")
    mp.expect(rf"Requesting {len(items)} waypoints", 20, mark)
    mp.expect(rf"Saved {len(items)} waypoints to", 30, mark)
    listed = [ln for ln in mp.lines[mark:] if ln.startswith(("16 ", "22 ", "19 ", "30 ", "21 "))]
    assert [int(ln.split()[0]) for ln in listed[-len(items) + 1 :]] == [it.command for it in items[1:]]
    mark = mp.send("arm throttle")
    mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", 20, mark)
    mark = mp.send("mode AUTO")
    mp.expect(r"DO_SET_MODE: ACCEPTED", 20, mark)
    mp.expect(r"\bMode AUTO\b", 20, mark, what="AUTO shown by name")
    for seq in range(2, len(items)):  # MAVProxy announces each change of MISSION_CURRENT (1 is current since upload)
        mp.expect(rf"^waypoint {seq}\b", FLIGHT_WALL_S, mark, what=f"MAVProxy's 'waypoint {seq}'")
    mp.expect(r"AP: Mission complete", FLIGHT_WALL_S, mark, what="the vehicle's 'Mission complete'")


# -- MAVSDK -------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mavsdk_server(vehicle, tmp_path_factory):
    System, server = import_mavsdk()
    log = tmp_path_factory.mktemp("mavsdk") / "mavsdk_server.log"
    proc, port = start_mavsdk_server(server, vehicle.urls["mavsdk"], log)
    yield System, port, log
    stop_process(proc)


async def connected(System, port: int):
    drone = System(mavsdk_server_address="127.0.0.1", port=port)
    await asyncio.wait_for(drone.connect(), 30)
    await first(drone.core.connection_state(), lambda s: s.is_connected, 30, "connection")
    await first(drone.telemetry.health(), lambda h: h.is_armable, 60, "is_armable")
    return drone


async def to_the_end(drone, what: str) -> list[tuple[int, int]]:
    """MAVSDK's mission_progress until current == total; every progress seen."""
    seen: list[tuple[int, int]] = []

    def done(p) -> bool:
        seen.append((p.current, p.total))
        return p.total > 0 and p.current == p.total

    await first(drone.mission_raw.mission_progress(), done, FLIGHT_WALL_S, f"{what}: mission_progress to the end")
    return seen


def run_mavsdk(coro, log) -> object:
    try:
        return asyncio.run(asyncio.wait_for(coro, 300))
    except BaseException as exc:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-25:]) if log.exists() else ""
        raise AssertionError(f"{exc}\nmavsdk_server log ({log}):\n{tail}") from exc


def test_mavsdk_mission_raw(vehicle, watcher, acc_m, mavsdk_server):
    System, port, log = mavsdk_server
    from mavsdk.mission_raw import MissionItem as RawItem

    items = read_mission(SIX.with_suffix(".plan")).items
    raw = [
        RawItem(it.seq, it.frame, it.command, int(it.seq == 1), it.autocontinue, *it.params, it.x, it.y, it.z, 0)
        for it in items
    ]

    async def fly():
        drone = await connected(System, port)
        # MAVSDK's own readers of QGroundControl's and Mission Planner's files take the example files as written
        plan = await drone.mission_raw.import_qgroundcontrol_mission(str(SIX.with_suffix(".plan")))
        wpl = await drone.mission_raw.import_mission_planner_mission(str(SIX.with_suffix(".waypoints")))
        # (3.17.4's Mission Planner importer puts an item of its own before the file's home line: left out here)
        imported = (plan.mission_items, wpl.mission_items[1:])
        await drone.mission_raw.upload_mission(raw)
        back = await drone.mission_raw.download_mission()
        await drone.action.arm()
        await first(drone.telemetry.armed(), bool, 20, "armed")
        await drone.mission_raw.start_mission()
        progress = await to_the_end(drone, "mission_raw")
        return imported, back, progress

    since = start_time(watcher)
    with read_meanwhile(watcher):
        imported, back, progress = run_mavsdk(fly(), log)
    for what, got in zip(("the .plan", "the .waypoints"), imported, strict=True):
        theirs = [(g.command, INT_FRAME.get(g.frame, g.frame), round(g.z, 3), round(g.param1, 3), g.x) for g in got]
        ours = [
            (it.command, INT_FRAME.get(it.frame, it.frame), round(it.z, 3), round(it.param1, 3), it.x) for it in items
        ]
        assert theirs == ours, f"MAVSDK reads {what} otherwise: {theirs}"
    assert [(b.command, round(b.z, 3)) for b in back[1:]] == [(it.command, round(it.z, 3)) for it in items[1:]]
    landed_and_disarmed(watcher)
    summary = check_flight(flight_rows(vehicle, watcher, since), SIX_REACHED, acc_m, optional=(6,))
    print(f"\nMAVSDK mission_raw: {summary}; progress {sorted(set(progress))}")


def test_mavsdk_mission_plan_ending_in_rtl(vehicle, watcher, acc_m, mavsdk_server):
    System, port, log = mavsdk_server
    from mavsdk.mission import MissionItem, MissionPlan

    home = read_mission(SIX.with_suffix(".plan")).items[0]
    lat, lon, nan = home.x / 1e7, home.y / 1e7, math.nan

    def waypoint(alt_m: float, loiter_s: float = nan, action=MissionItem.VehicleAction.NONE) -> MissionItem:
        return MissionItem(
            lat, lon, alt_m, nan, False, nan, nan, MissionItem.CameraAction.NONE, loiter_s, nan, nan, nan, nan, action
        )

    # The plugin numbers its items from 0 and adds no home (MAVSDK issue 2023: ArduPilot wants home as item 0 and
    # "the mission plugin" does not send it), so the first item stands in for home: the vehicle keeps its own.
    # Then the six-item plan as the plugin can say it: takeoff 10 m, waypoint 15 m held 3 s, 5 s more at 15 m,
    # down to 8 m, held 2 s there; a loiter time becomes a NAV_DELAY after its waypoint; RTL instead of the land.
    plan = MissionPlan(
        [
            waypoint(0.0),
            waypoint(10.0, action=MissionItem.VehicleAction.TAKEOFF),
            waypoint(15.0, 3.0),
            waypoint(15.0, 5.0),
            waypoint(8.0),
            waypoint(8.0, 2.0),
        ]
    )

    async def fly():
        drone = await connected(System, port)
        await drone.mission.set_return_to_launch_after_mission(True)
        await drone.mission.upload_mission(plan)
        await drone.action.arm()
        await first(drone.telemetry.armed(), bool, 20, "armed")
        await drone.mission.start_mission()
        end = time.monotonic() + FLIGHT_WALL_S
        while not await drone.mission.is_mission_finished():
            assert time.monotonic() < end, "MAVSDK: is_mission_finished still False"
            await first(drone.mission.mission_progress(), lambda _p: True, 30, "mission_progress")
        return await drone.mission_raw.download_mission()

    since = start_time(watcher)
    with read_meanwhile(watcher):
        uploaded = run_mavsdk(fly(), log)
    commands = [it.command for it in uploaded]
    assert commands[-1] == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, commands
    delays = [it.param1 for it in uploaded if it.command == mavlink.MAV_CMD_NAV_DELAY]
    assert delays == [3.0, 5.0, 2.0], commands  # the holds went up as NAV_DELAY items
    landed_and_disarmed(watcher, vehicle_s=120.0)
    assert abs(watcher.state.alt_m) < 0.5, "RTL did not land at home"
    rows = flight_rows(vehicle, watcher, since)
    flown = (mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_DELAY)
    nav = [k for k, c in enumerate(commands) if k > 0 and c in flown]  # item 0: home
    summary = check_flight(rows, nav, acc_m, optional=tuple(k for k in range(len(commands)) if k not in nav))
    print(f"\nMAVSDK mission plan ({commands}): {summary}")


# -- QGroundControl ------------------------------------------------------------------------------------------
def qgc_upload(qgc: Qgc, items) -> None:
    """PlanManager's write: MISSION_COUNT, MISSION_ITEM_INT for each MISSION_REQUEST_INT, the vehicle's ACK."""
    qgc.conn.mav.mission_count_send(qgc.sysid, 1, len(items), 0)
    while True:
        m = qgc.recv(lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), 5.0, "req")
        if m.get_type() == "MISSION_ACK":
            assert m.type == mavlink.MAV_MISSION_ACCEPTED, f"upload refused: {m}"
            return
        it = items[m.seq]
        qgc.conn.mav.mission_item_int_send(
            qgc.sysid, 1, it.seq, it.frame, it.command, 0, it.autocontinue, *it.params, it.x, it.y, it.z, 0
        )


def qgc_arm_in_guided(qgc: Qgc) -> None:
    """APMFirmwarePlugin::startMission on the ground: GUIDED (validated by HEARTBEAT), arm (within 1.5 s)."""
    qgc.set_mode(GUIDED)
    assert qgc.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    qgc.recv(lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & 128, 1.5, "the armed HEARTBEAT within 1.5 s")


def test_qgc_start_mission_and_refusal_without_takeoff(vehicle, watcher, acc_m):
    items = read_mission(SIX.with_suffix(".plan")).items
    qgc = Qgc(vehicle.urls["gcs"])
    try:
        hb = qgc.recv(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, 30, "HEARTBEAT")
        qgc.sysid = hb.get_srcSystem()
        since = start_time(watcher)
        with read_meanwhile(watcher):
            qgc_upload(qgc, items)
            qgc_arm_in_guided(qgc)
            assert qgc.command(mavlink.MAV_CMD_MISSION_START, 0, 0) == mavlink.MAV_RESULT_ACCEPTED
            qgc.recv(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 3, 5.0, "AUTO shown by HEARTBEAT")
            qgc.wait_landed_and_disarmed(vehicle_s=120.0)
        summary = check_flight(flight_rows(vehicle, watcher, since), SIX_REACHED, acc_m, optional=(6,))

        # No takeoff item: from the ground, AUTO is refused with the reason (ArduCopter: "Missing Takeoff Cmd").
        # The refusal is of an armed vehicle: DISARM_DELAY's auto-disarm kept from ending it first.
        no_takeoff = renumber([items[0], *items[2:]])
        start_time(watcher)
        disarm_delay_s = watcher.param_get("DISARM_DELAY")
        watcher.param_set("DISARM_DELAY", 127.0)
        with read_meanwhile(watcher):
            qgc_upload(qgc, no_takeoff)
            qgc_arm_in_guided(qgc)
            n_texts = len(watcher.state.texts)
            result = qgc.command(mavlink.MAV_CMD_MISSION_START, 0, 0)
        assert result != mavlink.MAV_RESULT_ACCEPTED
        watcher.pump(0.5)
        reasons = watcher.state.texts[n_texts:]
        assert any("takeoff" in t.lower() for t in reasons), f"no reason given: {reasons}"
        assert qgc.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 3) != mavlink.MAV_RESULT_ACCEPTED
        assert watcher.state.mode == "GUIDED" and watcher.state.landed == "ON_GROUND"
        assert qgc.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_ACCEPTED
        watcher.param_set("DISARM_DELAY", disarm_delay_s)
    finally:
        qgc.conn.close()
    print(f"\nQGC Start Mission: {summary}; without a takeoff item: {reasons}")
