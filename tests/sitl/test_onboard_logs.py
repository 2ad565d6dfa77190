"""Onboard logs from a real lockstep vehicle (issue 21, must-show 2): after a flight the .bin is on disk;
QGroundControl's log-download sequence, played message for message through the fault proxy with 10 % of the
vehicle's datagrams lost, gets a file equal to it; pymavlink's DFReader and mavlogdump.py read it; its CTUN
altitude matches the .tlog's within 1 cm. The download speed is printed (pytest -s)."""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.DFReader import DFReader_binary

from gcs_scripts.client import VehicleClient
from gcs_scripts.commands.log import BIN_CHUNKS, DATA_BYTES, download_log, list_logs
from sim_bridge.sitl.pytest_plugin import SitlVehicle, claim_instance
from sim_bridge.tools.fault_proxy import FaultProxy, Faults

from .test_faults import free_udp_port

pytestmark = pytest.mark.sitl

WALL_S = 120.0


def tlog_altitude(paths: list[Path]) -> tuple[np.ndarray, np.ndarray]:
    """(vehicle time s, estimated altitude m) of every LOCAL_POSITION_NED in the .tlogs."""
    t, alt = [], []
    for path in paths:
        conn = mavutil.mavlink_connection(str(path))
        while (m := conn.recv_match(type="LOCAL_POSITION_NED")) is not None:
            t.append(m.time_boot_ms / 1000.0)
            alt.append(-m.z)
        conn.close()
    order = np.argsort(t)
    return np.asarray(t)[order], np.asarray(alt)[order]


@pytest.fixture
def lossy_vehicle(tmp_path):
    client_port = free_udp_port()
    proxy = FaultProxy(
        ("127.0.0.1", 0), ("127.0.0.1", client_port), Faults(drop_pct=10, direction="a_to_b"), seed=21
    ).start()
    instance, lock = claim_instance()
    v = SitlVehicle(
        instance,
        lock,
        tmp_path / f"logs-{instance}",
        connect=False,
        speed=4.0,
        autopilot_args=["--gcs", f"udpout:127.0.0.1:{proxy.listen_addr[1]}"],
    )
    c = VehicleClient(f"udpin:127.0.0.1:{client_port}", timeout_s=20.0).connect()
    try:
        yield v, c
    finally:
        c.close()
        v.close()
        proxy.stop()


def test_a_flight_log_downloaded_as_qgc_does_equals_the_file(lossy_vehicle, tmp_path):
    v, c = lossy_vehicle
    c.wait_ready(wall_s=30.0)
    c.arm()
    c.takeoff(5.0)
    c.wait_altitude(5.0, 0.3, hold_s=2.0, vehicle_s=30.0, wall_s=30.0)
    c.land()
    c.wait_landed(vehicle_s=60.0, wall_s=60.0)
    path = v.log_dir / f"bin-{v.sysid}" / "00000001.BIN"
    entries: list = []
    for _ in range(20):  # the log closes at disarm and reaches the disk at the next flush
        c.pump(0.5)
        entries = list_logs(c, 5.0)
        if entries and path.exists() and entries[0].size == path.stat().st_size:
            break
    assert [(e.id, e.num_logs) for e in entries] == [(1, 1)]
    on_disk = path.read_bytes()
    assert entries[0].size == len(on_disk) > 10_000

    t0 = time.monotonic()
    data, requests = download_log(c, 1, len(on_disk), WALL_S)  # vtol-gcs log download: QGC's sequence
    wall_s = time.monotonic() - t0
    print(
        f"\nlog download: {len(data)} B in {wall_s:.2f} s ({len(data) / wall_s / 1000:.1f} kB/s), {requests} requests"
    )
    assert requests > -(-len(on_disk) // (DATA_BYTES * BIN_CHUNKS))  # holes were asked for again
    assert data == on_disk

    local = tmp_path / "downloaded.BIN"
    local.write_bytes(data)
    reader = DFReader_binary(str(local))
    ctun = []
    while (m := reader.recv_match(type="CTUN")) is not None:
        ctun.append((m.TimeUS / 1e6, m.Alt))
    assert len(ctun) > 50 and max(a for _, a in ctun) == pytest.approx(5.0, abs=0.5)
    dump = subprocess.run(
        [sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "CTUN", str(local)],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    assert dump.stdout.count("CTUN") == len(ctun)

    # The same estimate in the .tlog (LOCAL_POSITION_NED at 10 Hz), interpolated to each CTUN row's time.
    t_tlog, alt_tlog = tlog_altitude(v.tlogs())
    t_ctun = np.array([t for t, _ in ctun])
    inside = (t_ctun >= t_tlog[0]) & (t_ctun <= t_tlog[-1])
    diff = np.abs(np.interp(t_ctun[inside], t_tlog, alt_tlog) - np.array([a for _, a in ctun])[inside])
    assert inside.sum() > 50 and diff.max() <= 0.01, diff.max()


def test_vtol_gcs_log_list_download_erase(sitl_factory, tmp_path):
    from .test_gcs_tools import gcs, url

    sitl = sitl_factory(speed=4.0)  # paced: at full speed the auto-disarm can come before the takeoff under load
    c = sitl.client
    c.wait_ready(vehicle_s=20.0)
    code, obj, _, _ = gcs("log", "list", "--url", url(sitl))
    assert code == 0 and obj["logs"] == []
    c.arm()
    c.takeoff(3.0)
    c.wait_altitude(3.0, 0.3, hold_s=1.0, vehicle_s=30.0)
    code, obj, _, _ = gcs("log", "erase", "--url", url(sitl))  # armed: refused, the log in progress kept
    assert code != 0 and [log["id"] for log in obj["logs"]] == [1]
    c.land()
    c.wait_landed(vehicle_s=60.0)
    path = sitl.log_dir / f"bin-{sitl.sysid}" / "00000001.BIN"
    for _ in range(20):
        c.pump(0.5)
        code, obj, _, _ = gcs("log", "list", "--url", url(sitl))
        if obj["logs"] and obj["logs"][0]["size"] == path.stat().st_size:
            break
    out = tmp_path / "flight.bin"
    code, obj, _, _ = gcs("log", "download", "1", "-o", str(out), "--url", url(sitl))
    assert code == 0 and out.read_bytes() == path.read_bytes(), obj
    code, obj, _, _ = gcs("log", "erase", "--url", url(sitl))
    assert code == 0 and obj["logs"] == [] and not path.exists()
