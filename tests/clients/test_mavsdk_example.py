"""MAVSDK-Python's own example, ``examples/takeoff_and_land.py``, in substance unmodified, against the default vehicle.

The example connects, waits for ``connection_state().is_connected``, then loops over ``telemetry.health()`` until
``is_global_position_ok and is_home_position_ok``; only then arms, takes off, sleeps, lands. A vehicle without a GPS
(or without a home position) leaves a user stuck in that loop: the vehicle must get through it within 10 s of wall
time. The example's own ``asyncio.sleep`` is kept (it is the example's flight time, not a synchronisation); the test
then waits, on MAVSDK's own telemetry, for the landing it commanded.
"""

from __future__ import annotations

import asyncio
import time

import pytest

from .helpers import start_mavsdk_server, stop_process
from .test_mavsdk import first, import_mavsdk

pytestmark = pytest.mark.clients

SPEED = 4.0  # paced lockstep: the example's wall-clock sleeps keep their meaning
HEALTH_LOOP_S = 10.0  # the bar: through the example's health loop within this much wall time


async def takeoff_and_land(System, grpc_port: int) -> dict:
    """The example's steps, with its prints turned into a record of what happened and when."""
    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    await asyncio.wait_for(drone.connect(), 30)
    async for state in drone.core.connection_state():
        if state.is_connected:
            break
    t0 = time.monotonic()
    async for health in drone.telemetry.health():
        if health.is_global_position_ok and health.is_home_position_ok:
            break
        if time.monotonic() - t0 > HEALTH_LOOP_S:
            raise AssertionError(f"MAVSDK example: health loop not through within {HEALTH_LOOP_S:g} s: {health}")
    health_s = time.monotonic() - t0
    await drone.action.arm()
    await drone.action.takeoff()
    await asyncio.sleep(10)
    await drone.action.land()
    await first(drone.telemetry.in_air(), lambda a: not a, 90, "in_air = False (landed)")
    await first(drone.telemetry.armed(), lambda a: not a, 60, "disarmed")
    return {"health_loop_s": health_s}


def test_mavsdk_takeoff_and_land_example(sitl_factory, tmp_path):
    System, server = import_mavsdk()
    vehicle = sitl_factory(speed=SPEED)
    log = tmp_path / "mavsdk_server.log"
    server_proc, grpc_port = start_mavsdk_server(server, vehicle.urls["mavsdk"], log)
    try:
        info = asyncio.run(asyncio.wait_for(takeoff_and_land(System, grpc_port), 240))
    except BaseException as exc:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-25:]) if log.exists() else ""
        raise AssertionError(f"{exc}\nmavsdk_server log ({log}):\n{tail}") from None
    finally:
        stop_process(server_proc)
    assert info["health_loop_s"] <= HEALTH_LOOP_S
    print(f"MAVSDK example: health loop through after {info['health_loop_s']:.2f} s of wall time")
