"""MAVSDK-Python, unmodified, flies the vehicle: connect, arm, takeoff to 10 m, hold, land, disarmed.

MAVSDK runs its own ``mavsdk_server`` (the binary inside the ``mavsdk`` wheel) listening where the autopilot
sends its MAVSDK stream (``udpin://127.0.0.1:14540+i``). The altitude checked is MAVSDK's own
``relative_altitude_m``; the hold is timed on the vehicle's clock (``time_boot_ms``), read from the fixture's
parallel pymavlink client.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
import warnings
from pathlib import Path

import pytest

from .helpers import CLIENT_SPEED, VehicleClock, start_mavsdk_server, stop_process

pytestmark = pytest.mark.clients

SPEED = CLIENT_SPEED
ALT_M, TOL_M, HOLD_S = 10.0, 0.3, 5.0


def import_mavsdk():
    try:
        with warnings.catch_warnings():
            # mavsdk 3.17.4 warns that the gRPC wrapper continues as 'mavsdk-grpc'; the API is the same.
            warnings.simplefilter("ignore", FutureWarning)
            import mavsdk
            import mavsdk.bin
            from mavsdk import System
    except ImportError as exc:
        pytest.fail(
            f"MAVSDK-Python is not installed ({exc}): install the test extras (make test, or pip install -e '.[test]')",
            pytrace=False,
        )
    server = Path(mavsdk.bin.__file__).parent / "mavsdk_server"
    if not server.is_file():
        pytest.fail(f"the mavsdk wheel has no mavsdk_server binary for this platform ({server})", pytrace=False)
    return System, server


async def first(stream, pred, timeout_s: float, what: str):
    """The first item of a MAVSDK subscription satisfying ``pred``, within ``timeout_s`` of wall time."""

    async def run():
        async for item in stream:
            if pred(item):
                return item
        raise AssertionError(f"MAVSDK: the {what} stream ended")

    try:
        return await asyncio.wait_for(run(), timeout_s)
    except TimeoutError:
        raise AssertionError(f"MAVSDK: {what} not seen within {timeout_s:g} s of wall time") from None


async def hold_altitude(drone, clock: VehicleClock, vehicle_s: float, wall_s: float) -> dict:
    """Until MAVSDK's relative altitude has stayed within ALT_M ± TOL_M for HOLD_S of vehicle time."""

    async def run():
        start_t = held_since = None
        samples = in_band = 0
        async for pos in drone.telemetry.position():
            t = clock.drain()
            if math.isnan(t):
                continue
            samples += 1
            start_t = t if start_t is None else start_t
            if abs(pos.relative_altitude_m - ALT_M) <= TOL_M:
                held_since = t if held_since is None else held_since
                in_band += 1
                if t - held_since >= HOLD_S:
                    return {
                        "alt_m": pos.relative_altitude_m,
                        "held_s": t - held_since,
                        "samples_held": in_band,
                        "took_vehicle_s": t - start_t,
                    }
            else:
                held_since, in_band = None, 0
            if t - start_t > vehicle_s:
                raise AssertionError(
                    f"MAVSDK: relative altitude not held at {ALT_M} ± {TOL_M} m for {HOLD_S} s "
                    f"within {vehicle_s} s of vehicle time (last {pos.relative_altitude_m:.2f} m)"
                )
        raise AssertionError("MAVSDK: the position stream ended")

    try:
        return await asyncio.wait_for(run(), wall_s)
    except TimeoutError:
        raise AssertionError(f"MAVSDK: altitude hold not complete within {wall_s:g} s of wall time") from None


async def fly(System, grpc_port: int, sysid: int, clock: VehicleClock) -> dict:
    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    await asyncio.wait_for(drone.connect(), 30)
    await first(drone.core.connection_state(), lambda s: s.is_connected, 30, "connection")
    info = {}
    health = await first(drone.telemetry.health(), lambda h: h.is_armable, 60, "is_armable (pre-arm checks)")
    # What MAVSDK's takeoff_and_land.py example waits for: SYS_STATUS' GPS bit present and healthy (a 3D fix) and a
    # HOME_POSITION received (MAVSDK telemetry_impl.cpp).
    health = await first(
        drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_home_position_ok, 10, "GPS fix and home"
    )
    info["health"] = str(health)
    await asyncio.wait_for(drone.action.arm(), 20)
    await first(drone.telemetry.armed(), bool, 20, "armed")
    await asyncio.wait_for(drone.action.set_takeoff_altitude(ALT_M), 20)
    info["takeoff_altitude_m"] = await asyncio.wait_for(drone.action.get_takeoff_altitude(), 20)
    await asyncio.wait_for(drone.action.takeoff(), 20)
    info["hold"] = await hold_altitude(drone, clock, vehicle_s=40.0, wall_s=120.0)
    await first(drone.telemetry.in_air(), bool, 20, "in_air = True")
    await asyncio.wait_for(drone.action.land(), 20)
    await first(drone.telemetry.in_air(), lambda a: not a, 90, "in_air = False (landed)")
    await first(drone.telemetry.armed(), lambda a: not a, 60, "disarmed")
    return info


@pytest.mark.parametrize("identity", ["arducopter", "generic"])
def test_mavsdk_takeoff_hold_land(sitl_factory, tmp_path, identity):
    System, server = import_mavsdk()
    vehicle = sitl_factory(speed=SPEED, autopilot_args=["--identity", identity])
    url = vehicle.urls["mavsdk"]
    assert url == f"udpin://127.0.0.1:{vehicle.proc.ports['mavsdk']}"
    log = tmp_path / "mavsdk_server.log"
    server_proc, grpc_port = start_mavsdk_server(server, url, log)
    clock = VehicleClock(vehicle.client.conn, vehicle.sysid)
    # A third ground station at the same time: a script on TCP 5760+10i watching the whole flight.
    from gcs_scripts.client import VehicleClient

    script = VehicleClient(vehicle.urls["tcp"], timeout_s=20.0).connect()
    seen = {"max_alt_m": 0.0, "states": set()}
    stop = threading.Event()

    def watch():
        while not stop.is_set():
            if script.recv(timeout_s=0.2) is not None:
                if not math.isnan(script.state.alt_m):
                    seen["max_alt_m"] = max(seen["max_alt_m"], script.state.alt_m)
                seen["states"].add(script.state.landed)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    t0 = time.monotonic()
    try:
        info = asyncio.run(asyncio.wait_for(fly(System, grpc_port, vehicle.sysid, clock), 300))
    except BaseException as exc:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-25:]) if log.exists() else ""
        code = server_proc.poll()
        raise AssertionError(
            f"{exc}\nmavsdk_server {f'exited with code {code}' if code is not None else 'running'}"
            f"; its log ({log}):\n{tail}"
        ) from exc
    finally:
        stop_process(server_proc)
        stop.set()
        watcher.join(5)
        script.close()
    assert seen["max_alt_m"] >= ALT_M - TOL_M and {"IN_AIR", "ON_GROUND"} <= seen["states"], seen
    wall = time.monotonic() - t0
    print(f"\nMAVSDK flight: {info}; wall {wall:.1f} s at lockstep speed {SPEED:g}")
    assert info["takeoff_altitude_m"] == pytest.approx(ALT_M)
    assert abs(info["hold"]["alt_m"] - ALT_M) <= TOL_M and info["hold"]["held_s"] >= HOLD_S
    # Position samples seen by MAVSDK during the hold (GLOBAL_POSITION_INT streams at several Hz).
    assert info["hold"]["samples_held"] >= 10
    # The fixture's own client agrees: on the ground and disarmed.
    st = vehicle.client.wait_landed(vehicle_s=30.0)
    assert st.landed == "ON_GROUND" and not st.armed
    assert "MAVSDK version" in log.read_text(errors="replace")
