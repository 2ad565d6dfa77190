"""Issue 21: the throttle stick from other tools, unmodified: MAVProxy's ``rc 3 1800`` (RC_CHANNELS_OVERRIDE) and
MAVSDK-Python's ``manual_control`` plugin (MANUAL_CONTROL) each climb the vehicle in ALT_HOLD.

The vehicle is paced at a few times real time: both tools send their sticks on wall-clock timers (MAVProxy
resends its overrides once a second, the test streams MAVSDK's at 20 Hz), and the stick is held until it changes,
so the climb does not depend on how many arrive per vehicle second; the stick-loss timeout is on wall time too."""

from __future__ import annotations

import asyncio
import time

import pytest

from gcs_scripts.client import VehicleClient

from .helpers import CLIENT_SPEED, before_cleanup, start_mavsdk_server, stop_process
from .test_mavproxy import expect_detected, start_mavproxy
from .test_mavsdk import first, import_mavsdk

pytestmark = pytest.mark.clients

SPEED = CLIENT_SPEED
ALT_M = 8.0
CLIMB_STICK_800_MPS = 1.25  # stick 800 with THR_DZ 100 and PILOT_SPEED_UP 250 cm/s: 250 * 200 / 400 cm/s


def airborne_in_alt_hold(client) -> None:
    client.wait_ready(vehicle_s=30.0)
    client.arm()
    client.takeoff(ALT_M)
    client.wait_altitude(ALT_M, 0.3, 1.0, vehicle_s=40.0)
    client.set_mode("ALT_HOLD")


def climb_over(client, vehicle_s: float) -> float:
    """The mean climb rate (m/s) over the next ``vehicle_s`` of vehicle time, from the client's altitude."""
    client.catch_up()
    t0, alt0 = client.state.time_s, client.state.alt_m
    client.wait(lambda s: s.time_s >= t0 + vehicle_s, vehicle_s=vehicle_s + 5.0, what="vehicle time", caught_up=True)
    return (client.state.alt_m - alt0) / (client.state.time_s - t0)


def test_mavproxy_rc_3_1800_climbs_in_alt_hold(sitl_factory, tmp_path):
    vehicle = sitl_factory(speed=SPEED, connect=False)
    mp = start_mavproxy(vehicle, tmp_path)
    tcp = None
    try:
        expect_detected(mp, vehicle)
        tcp = VehicleClient(vehicle.urls["tcp"], timeout_s=30.0).connect()
        airborne_in_alt_hold(tcp)
        assert climb_over(tcp, 3.0) == pytest.approx(0.0, abs=0.1)  # no stick yet: holds
        mp.send("rc 3 1800")
        tcp.wait(lambda s: s.climb_mps > 1.0, vehicle_s=10.0, what="the climb to start")
        rate = climb_over(tcp, 4.0)
        assert rate == pytest.approx(CLIMB_STICK_800_MPS, rel=0.1)
        mp.send("rc 3 1500")
        tcp.wait(lambda s: abs(s.climb_mps) < 0.1, vehicle_s=5.0, what="the climb to stop", hold_s=2.0)
        mp.send("rc 3 0")  # released: holds, and no stick-loss failsafe
        assert climb_over(tcp, 5.0) == pytest.approx(0.0, abs=0.1)
        assert tcp.state.mode == "ALT_HOLD"
        print(f"\nMAVProxy rc 3 1800: {rate:.3f} m/s (expected {CLIMB_STICK_800_MPS} m/s)")
    finally:
        mp.close()
        if tcp is not None:
            tcp.close()
    assert "Traceback" not in before_cleanup(mp.output()), mp.tail()


async def stream_sticks(System, grpc_port: int, phases: list[tuple[float, float]]) -> int:
    """MANUAL_CONTROL from MAVSDK's manual_control plugin: each (z, wall seconds) of ``phases`` in turn, at 20 Hz."""
    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    await asyncio.wait_for(drone.connect(), 30)
    await first(drone.core.connection_state(), lambda s: s.is_connected, 30, "connection")
    sent = 0
    for z, wall_s in phases:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            await drone.manual_control.set_manual_control_input(0.0, 0.0, z, 0.0)
            sent += 1
            await asyncio.sleep(0.05)  # the stream's period (a joystick's rate), not a synchronisation
    return sent


def test_mavsdk_manual_control_climbs_in_alt_hold(sitl_factory, tmp_path):
    System, server = import_mavsdk()
    vehicle = sitl_factory(speed=SPEED)
    c = vehicle.client
    c.param_set("SYSID_MYGCS", 245)  # MAVSDK's system id, as an ArduCopter user sets it
    airborne_in_alt_hold(c)
    server_proc, grpc_port = start_mavsdk_server(server, vehicle.urls["mavsdk"], tmp_path / "mavsdk_server.log")
    try:
        c.catch_up()
        alt0 = c.state.alt_m
        sent = asyncio.run(asyncio.wait_for(stream_sticks(System, grpc_port, [(1.0, 2.0), (0.5, 1.0)]), 120))
    finally:
        stop_process(server_proc)
    c.catch_up()
    climbed_m = c.state.alt_m - alt0
    print(f"\nMAVSDK manual_control z=1 for 2 s then 0.5 for 1 s of wall time: {sent} sent, climbed {climbed_m:.2f} m")
    assert sent > 30
    assert climbed_m > 2.0  # full stick: 2.5 m/s once the stream (and the ramp) started
    # The stream stopped at mid stick: the vehicle holds, until RC_OVERRIDE_TIME (3 s of wall time) has passed
    # and FS_THR_ENABLE 1 (the default) returns it.
    c.wait(lambda s: s.mode == "RTL", vehicle_s=1e9, what="RTL after the stream stopped", wall_s=15.0)
