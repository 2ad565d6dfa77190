"""MAVSDK-Python's LogFiles plugin (its ``logfile_download.py`` example's calls) against the vehicle after a flight:
``get_entries`` lists the .bin and ``download_log_file`` gets a file equal to the one on disk."""

from __future__ import annotations

import asyncio

import pytest

from .helpers import short_flight, start_mavsdk_server, stop_process
from .test_mavsdk import SPEED, import_mavsdk

pytestmark = pytest.mark.clients


async def download(System, grpc_port: int, local) -> list:
    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    await asyncio.wait_for(drone.connect(), 30)
    async for state in drone.core.connection_state():
        if state.is_connected:
            break
    entries = await asyncio.wait_for(drone.log_files.get_entries(), 60)
    async for progress in drone.log_files.download_log_file(entries[0], str(local)):
        if progress.progress >= 1.0:
            break
    return entries


def test_mavsdk_log_files_downloads_the_flight_log(sitl_factory, tmp_path):
    System, server = import_mavsdk()
    vehicle = sitl_factory(speed=SPEED)
    c = vehicle.client
    short_flight(c)
    on_disk = vehicle.log_dir / f"bin-{vehicle.sysid}" / "00000001.BIN"
    c.pump(2.0)  # the log reaches the disk at the flush after disarming
    log = tmp_path / "mavsdk_server.log"
    server_proc, grpc_port = start_mavsdk_server(server, vehicle.urls["mavsdk"], log)
    local = tmp_path / "flight.bin"
    try:
        entries = asyncio.run(asyncio.wait_for(download(System, grpc_port, local), 180))
    finally:
        stop_process(server_proc)
    assert [(e.id, e.size_bytes) for e in entries] == [(entries[0].id, on_disk.stat().st_size)]
    assert local.read_bytes() == on_disk.read_bytes()
