"""A fake vehicle on loopback for the client's unit tests: a UDP socket that sends pymavlink messages to a client's
port and hands each message it receives to ``on_message`` on a thread of its own."""

from __future__ import annotations

import contextlib
import socket
import threading
from collections.abc import Callable, Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_scripts.client import VehicleClient


def free_udp_port() -> int:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    return port


class LoopbackVehicle:
    """Sysid 7's autopilot. ``start()`` serves; subclasses answer in ``on_message``."""

    def __init__(self, client_port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.dest = ("127.0.0.1", client_port)
        self.mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1)
        self.running = True
        self.thread = threading.Thread(target=self._serve, daemon=True)

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)

    def heartbeat(self) -> None:
        self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 0))

    def on_message(self, msg) -> None:
        """One message from the client (the serving thread's)."""

    def _serve(self) -> None:
        parser = mavlink.MAVLink(None)
        while self.running:
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            for msg in parser.parse_buffer(data) or []:
                self.on_message(msg)

    def close(self) -> None:
        self.running = False
        self.thread.join(timeout=2.0)
        self.sock.close()


@contextlib.contextmanager
def connected(make: Callable[[int], LoopbackVehicle], before: Callable[[LoopbackVehicle], None] = lambda v: None
              ) -> Iterator[tuple[VehicleClient, LoopbackVehicle]]:  # fmt: skip
    """A client connected to the fake ``make(port)`` (its heartbeat heard); ``before`` runs before the fake serves."""
    port = free_udp_port()
    client = VehicleClient(f"udpin:127.0.0.1:{port}", timeout_s=5.0)
    vehicle = make(port)
    vehicle.heartbeat()
    client.connect()
    before(vehicle)
    vehicle.thread.start()
    try:
        yield client, vehicle
    finally:
        vehicle.close()
        client.close()
