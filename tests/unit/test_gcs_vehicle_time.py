"""VehicleClient.vehicle_time (gcs_scripts/client.py): what a command measures from is the vehicle's time once a
message has carried it, never the NaN of a client that has heard only HEARTBEATs and acks (a vehicle whose clock a
lossless client holds answers those, and sends no telemetry); no such message within its wall budget is an error."""

from __future__ import annotations

import socket

import pytest
from pymavlink import mavutil

from gcs_scripts.client import VehicleClient, VehicleError

pytestmark = pytest.mark.unit


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def vehicle_and_client():
    port = _free_udp_port()
    client = VehicleClient(f"udpin:127.0.0.1:{port}", timeout_s=5.0)
    vehicle = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)

    def heartbeat() -> None:
        vehicle.mav.heartbeat_send(2, 3, 0, 0, 0)  # a quadrotor, ArduPilot

    heartbeat()
    client.connect()
    yield vehicle, client, heartbeat
    client.close()
    vehicle.close()


def test_no_timed_message_is_an_error_not_a_nan(vehicle_and_client):
    vehicle, client, heartbeat = vehicle_and_client
    heartbeat()
    with pytest.raises(VehicleError, match="no message with the vehicle's time within 0.3 s"):
        client.vehicle_time(wall_s=0.3)


def test_the_first_timed_message_gives_the_vehicle_time(vehicle_and_client):
    vehicle, client, heartbeat = vehicle_and_client
    vehicle.mav.system_time_send(0, 12_345)
    assert client.vehicle_time(wall_s=5.0) == pytest.approx(12.345)
    vehicle.mav.system_time_send(0, 13_000)
    client.pump(0.2)
    assert client.vehicle_time(wall_s=0.0) == pytest.approx(13.0)  # known: no wait
