"""With the sim's IMU on (its default), MAVSDK-Python's ``telemetry.health()`` reports every field true, and
``health_all_ok``, within 5 s of the vehicle's start; QGroundControl's sensor checks read the same SYS_STATUS bits.

MAVSDK (telemetry_impl.cpp ``process_sys_status``, for ArduPilot as for PX4) takes each calibration from SYS_STATUS:
``is_gyrometer_calibration_ok`` is 3D_GYRO present and healthy, the accelerometer's 3D_ACCEL, the magnetometer's
3D_MAG; ``is_armable`` PREARM_CHECK healthy; global and local position the GPS bit; home a HOME_POSITION. QGroundControl
(Vehicle::_handleSysStatus) keeps unhealthy = enabled & ~health, and its pre-flight Sensors check fails on any of
3D_MAG, 3D_ACCEL, 3D_GYRO, ABSOLUTE_PRESSURE, DIFFERENTIAL_PRESSURE, GPS, AHRS among them; its compass indicator
is 3D_MAG present and not unhealthy.

The vehicle runs in lockstep at real-time pace (speed 1), so "within 5 s of start" is the vehicle's own
``time_boot_ms``, read from its pymavlink client, when MAVSDK first reports every field true. mavsdk_server and
MAVSDK-Python are started before the vehicle, as a ground station usually is: their own start-up, seconds on a
loaded machine, is not counted in the vehicle's 5 s. Without the
IMU (``--no-imu``) the three bits stay clear and MAVSDK leaves the calibrations false.
"""

from __future__ import annotations

import asyncio
import math

import pytest

from autopilot.wire.dialect import MAV
from autopilot.wire.instance import ports
from gcs_scripts.client import VehicleClient
from sim_bridge.sitl.pytest_plugin import SitlVehicle, claim_instance, vehicle_urls

from .helpers import start_mavsdk_server, stop_process
from .test_mavsdk import first, import_mavsdk

pytestmark = pytest.mark.clients

SPEED = 1.0  # vehicle seconds per wall second: the 5 s bar is the user's 5 s
HEALTH_BY_S = 5.0
IMU_BITS = MAV.MAV_SYS_STATUS_SENSOR_3D_GYRO | MAV.MAV_SYS_STATUS_SENSOR_3D_ACCEL | MAV.MAV_SYS_STATUS_SENSOR_3D_MAG
QGC_CHECKED = IMU_BITS | (
    MAV.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | MAV.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    | MAV.MAV_SYS_STATUS_SENSOR_GPS
    | MAV.MAV_SYS_STATUS_AHRS
)
FIELDS = (
    "is_gyrometer_calibration_ok",
    "is_accelerometer_calibration_ok",
    "is_magnetometer_calibration_ok",
    "is_local_position_ok",
    "is_global_position_ok",
    "is_home_position_ok",
    "is_armable",
)


class Watch:
    """The vehicle's clock and latest SYS_STATUS from the vehicle's pymavlink client, read without blocking."""

    def __init__(self, conn, sysid: int) -> None:
        self.conn, self.sysid = conn, sysid
        self.time_s = math.nan
        self.sys_status = None

    def drain(self, max_msgs: int = 2000) -> float:
        for _ in range(max_msgs):
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                break
            if msg.get_srcSystem() != self.sysid:
                continue
            kind = msg.get_type()
            if kind in ("GLOBAL_POSITION_INT", "SYSTEM_TIME"):
                self.time_s = msg.time_boot_ms / 1000.0
            elif kind == "SYS_STATUS":
                self.sys_status = msg
        return self.time_s


async def health_all_true(System, grpc_port: int, start_vehicle, wall_s: float) -> dict:
    """MAVSDK-Python connecting to its server (which opens its gRPC port once it hears a vehicle) while the vehicle
    starts, so neither program's own start-up is the vehicle's time; then the first health() with every field true.
    ``start_vehicle()`` starts its processes here, before gRPC runs in this process (see autopilot.wire.lifetime);
    the test's own client connects to it in a thread, beside MAVSDK's connection."""
    vehicle = start_vehicle()
    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    connecting = asyncio.ensure_future(drone.connect())
    vehicle.client = await asyncio.to_thread(VehicleClient(vehicle.urls["tcp"], timeout_s=20.0).connect)
    await asyncio.wait_for(connecting, 30)
    watch = Watch(vehicle.client.conn, vehicle.sysid)
    await first(drone.core.connection_state(), lambda s: s.is_connected, 30, "connection")

    async def run():
        async for health in drone.telemetry.health():
            t = watch.drain()
            if all(getattr(health, f) for f in FIELDS):
                return {"vehicle_s": t, "health": health}
        raise AssertionError("MAVSDK: the health stream ended")

    try:
        got = await asyncio.wait_for(run(), wall_s)
    except TimeoutError:
        raise AssertionError(f"MAVSDK: health() not all true within {wall_s:g} s of wall time") from None
    got["all_ok"] = await first(drone.telemetry.health_all_ok(), bool, 10, "health_all_ok")
    got["watch"] = watch
    return got


async def position_health(System, grpc_port: int):
    """The first health() with global and home position OK: MAVSDK 3.x sets global position from SYS_STATUS' GPS
    bit in the same update that judges the three calibrations, so that sample says what SYS_STATUS carried."""
    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    await asyncio.wait_for(drone.connect(), 30)
    await first(drone.core.connection_state(), lambda s: s.is_connected, 30, "connection")
    return await first(
        drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_home_position_ok, 20, "global and home"
    )


def run_client(coro_fn, mavsdk_url: str, tmp_path, *args):
    System, server = import_mavsdk()
    log = tmp_path / "mavsdk_server.log"
    server_proc, grpc_port = start_mavsdk_server(server, mavsdk_url, log)
    try:
        return asyncio.run(asyncio.wait_for(coro_fn(System, grpc_port, *args), 120))
    except BaseException as exc:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-25:]) if log.exists() else ""
        raise AssertionError(f"{exc}\nmavsdk_server log ({log}):\n{tail}") from exc
    finally:
        stop_process(server_proc)


def test_mavsdk_health_all_ok_within_5_s_and_qgc_sensors_healthy(tmp_path):
    instance, lock = claim_instance()
    started: list[SitlVehicle] = []

    def start_vehicle() -> SitlVehicle:
        started.append(SitlVehicle(instance, lock, tmp_path / f"vehicle-{instance}", connect=False, speed=SPEED))
        return started[0]

    try:
        got = run_client(health_all_true, vehicle_urls(ports(instance))["mavsdk"], tmp_path, start_vehicle, 30.0)
    finally:
        for v in started:
            v.close()
        if not started:
            lock.close()
    watch = got["watch"]
    print(f"\nMAVSDK health() all true at vehicle time {got['vehicle_s']:.2f} s: {got['health']}")
    assert got["vehicle_s"] <= HEALTH_BY_S and got["all_ok"] is True
    st = watch.sys_status
    assert st is not None
    present, enabled, health = (
        st.onboard_control_sensors_present,
        st.onboard_control_sensors_enabled,
        st.onboard_control_sensors_health,
    )
    assert present & IMU_BITS == enabled & IMU_BITS == health & IMU_BITS == IMU_BITS
    unhealthy = enabled & ~health  # QGroundControl's
    assert not unhealthy & QGC_CHECKED, f"QGC's Sensors check fails on {unhealthy & QGC_CHECKED:#x}"
    assert present & MAV.MAV_SYS_STATUS_SENSOR_3D_MAG and not unhealthy & MAV.MAV_SYS_STATUS_SENSOR_3D_MAG  # compass


def test_without_the_imu_the_calibrations_stay_false(sitl_factory, tmp_path):
    vehicle = sitl_factory(speed=4.0, sim_args=["--no-imu"])
    health = run_client(position_health, vehicle.urls["mavsdk"], tmp_path)
    assert health.is_global_position_ok and health.is_home_position_ok
    assert not (
        health.is_gyrometer_calibration_ok
        or health.is_accelerometer_calibration_ok
        or health.is_magnetometer_calibration_ok
    ), health
    st = vehicle.client.conn.recv_match(type="SYS_STATUS", blocking=True, timeout=10)
    assert st is not None and not (st.onboard_control_sensors_present | st.onboard_control_sensors_health) & IMU_BITS
