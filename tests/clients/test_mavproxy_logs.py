"""MAVProxy 1.8.75, unmodified and headless, with the vehicle's onboard logs after a flight: ``log list`` lists the
.bin, ``log download`` gets a file equal to the one on disk, and ``ftp list /APM/LOGS`` shows it over MAVLink FTP."""

from __future__ import annotations

import pytest

from gcs_scripts.client import VehicleClient

from .helpers import CLIENT_SPEED, short_flight
from .test_mavproxy import expect_detected, start_mavproxy

pytestmark = pytest.mark.clients

SPEED = CLIENT_SPEED


def test_mavproxy_lists_and_downloads_the_flight_log(sitl_factory, tmp_path):
    vehicle = sitl_factory(speed=SPEED, connect=False)
    tcp = VehicleClient(vehicle.urls["tcp"], timeout_s=30.0).connect()  # flies; MAVProxy only reads the logs
    short_flight(tcp)
    mp = start_mavproxy(vehicle, tmp_path)
    try:
        expect_detected(mp, vehicle)
        on_disk = vehicle.log_dir / f"bin-{vehicle.sysid}" / "00000001.BIN"
        size = 0
        for _ in range(10):  # the log reaches the disk at the flush after disarming
            tcp.pump(0.5)
            mark = mp.send("log list")
            m = mp.expect(r"Log 1\s+numLogs 1 lastLog 1 size (\d+)", 20, mark, what="log list")
            size = int(m[1])
            if size == on_disk.stat().st_size:
                break
        assert size == on_disk.stat().st_size > 10_000
        local = tmp_path / "flight.bin"
        mark = mp.send(f"log download 1 {local}")
        mp.expect(rf"Finished downloading {local} \((\d+) bytes", 120, mark, what="log download")
        assert local.read_bytes() == on_disk.read_bytes()
        mark = mp.send("ftp list /APM/LOGS")
        assert int(mp.expect(r"00000001\.BIN\s+(\d+)", 20, mark, what="ftp list /APM/LOGS")[1]) == size
    finally:
        tcp.close()
        mp.close()
