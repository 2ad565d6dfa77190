"""MAVSDK-Python's own examples, unmodified (``mavsdk_examples/``, copied from MAVSDK-Python), fly a ``--identity px4``
vehicle, each judged on the simulator's truth (SIM_STATE) as the flight it commands.

The examples are PX4's: each runs ``System()`` (its own ``mavsdk_server`` on gRPC 50051) and connects to
``udpin://0.0.0.0:14540``, instance 0's MAVSDK stream. Each example file runs unmodified, as ``python example.py`` runs
it (``warped_example.py``), pointed at this module's vehicle, a free instance like every test's, and at a free gRPC
port, as a user edits the address for their vehicle (so a user's instance 0, or their own MAVSDK on 50051, may run
meanwhile); its ``asyncio.sleep`` delays divided by :data:`WARP` while the vehicle runs paced at ``SPEED·WARP``: each
second an example sleeps is :data:`SPEED` seconds of vehicle time, as at ``SPEED`` unwarped, and the figures below
scale with it. Between examples the test lands the vehicle (a pymavlink
client on the QGC port) where the example leaves it flying.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.core.params import SPECS
from sim_bridge.sitl.pytest_plugin import SitlVehicle, claim_instance

from .helpers import free_tcp_port
from .test_mavsdk import import_mavsdk

pytestmark = [pytest.mark.clients, pytest.mark.slow]

EXAMPLES = Path(__file__).parent / "mavsdk_examples"
WARPED = Path(__file__).parent / "warped_example.py"
SPEED = 4.0  # vehicle s per second an example sleeps
WARP = 4.0  # the examples' sleeps this many times shorter, the vehicle paced this many times faster
TOL_M = 0.6


@pytest.fixture(scope="module")
def px4(tmp_path_factory):
    import_mavsdk()  # a clear failure when MAVSDK is not installed
    instance, lock = claim_instance()
    v = SitlVehicle(instance, lock, tmp_path_factory.mktemp("px4-examples"), speed=SPEED * WARP,
                    autopilot_args=["--identity", "px4"])  # fmt: skip
    v.client.wait_ready(vehicle_s=30.0)
    yield v
    v.close()


class Truth:
    """Every SIM_STATE altitude, GPS_RAW_INT fix and STATUSTEXT the fixture's client hears while an example runs."""

    def __init__(self, vehicle: SitlVehicle) -> None:
        self.client = vehicle.client
        self.alts: list[tuple[float, float]] = []  # (vehicle time, true altitude)
        self.fixes: list[int] = []
        self.client.listeners.append(self.on_msg)

    def on_msg(self, msg) -> None:
        kind = msg.get_type()
        if kind == "SIM_STATE":
            self.alts.append((self.client.state.time_s, msg.alt))
        elif kind == "GPS_RAW_INT":
            self.fixes.append(msg.fix_type)

    def close(self) -> None:
        self.client.listeners.remove(self.on_msg)

    def peak_m(self) -> float:
        return max(a for _, a in self.alts)

    def between(self, t0: float, t1: float) -> list[float]:
        return [a for t, a in self.alts if t0 <= t <= t1]


def start(vehicle: SitlVehicle, name: str, log: Path) -> subprocess.Popen:
    """``python <example>.py`` as a user runs it (its sleeps warped, its vehicle this one, its mavsdk_server on a free
    gRPC port), in its own session (so the test can end goto's endless loop)."""
    with open(log, "wb") as fh:
        argv = [sys.executable, str(WARPED), str(WARP), vehicle.urls["mavsdk"], str(free_tcp_port()),
                str(EXAMPLES / f"{name}.py")]  # fmt: skip
        return subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=log.parent,
                                start_new_session=True)  # fmt: skip


def finished(vehicle: SitlVehicle, proc: subprocess.Popen, log: Path, wall_s: float) -> None:
    """The example ran to its end: exit code 0 within ``wall_s``; the fixture's client reads on meanwhile (its
    listeners see every message of the flight)."""
    end = time.monotonic() + wall_s
    while proc.poll() is None:
        if time.monotonic() > end:
            stop(proc)
            pytest.fail(
                f"{log.stem} did not end within {wall_s:g} s:\n{log.read_text(errors='replace')[-3000:]}", False
            )
        vehicle.client.pump(0.2)
    code = proc.returncode
    assert code == 0, f"{log.stem} exited {code}:\n{log.read_text(errors='replace')[-3000:]}"


def stop(proc: subprocess.Popen) -> None:
    """End the example (SIGINT, as Ctrl-C) and then what is left of its process group: the mavsdk_server its
    System() started outlives a Python killed by a signal, holding its gRPC port."""
    if proc.poll() is None:
        _signal_group(proc, signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            pass
    _signal_group(proc, signal.SIGKILL)
    if proc.poll() is None:
        proc.wait(10)


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)  # the example's own session (start_new_session): only it and its children
    except (ProcessLookupError, PermissionError):
        pass


def land(vehicle: SitlVehicle) -> None:
    """Back on the ground and disarmed for the next example."""
    c = vehicle.client
    c.catch_up()
    if c.state.armed and c.state.true_alt_m > 0.3:
        c.land()
    c.wait_landed(vehicle_s=120.0)


def wait_alt(vehicle: SitlVehicle, alt_m: float, what: str, hold_s: float = 2.0, vehicle_s: float = 90.0) -> float:
    s = vehicle.client.wait(lambda s: abs(s.true_alt_m - alt_m) <= TOL_M, vehicle_s, what, hold_s=hold_s)
    return s.time_s


def run(vehicle: SitlVehicle, tmp_path: Path, name: str):
    truth = Truth(vehicle)
    return truth, start(vehicle, name, tmp_path / f"{name}.log"), tmp_path / f"{name}.log"


def test_takeoff_and_land(px4, tmp_path):
    truth, proc, log = run(px4, tmp_path, "takeoff_and_land")
    try:
        tkoff = SPECS["TKOFF_ALT"].default  # MIS_TAKEOFF_ALT under PX4: the example takes off without an altitude
        wait_alt(px4, tkoff, "takeoff to MIS_TAKEOFF_ALT")
        finished(px4, proc, log, 90.0)
        px4.client.wait_landed(vehicle_s=120.0)
    finally:
        stop(proc)
        truth.close()
    assert abs(truth.peak_m() - tkoff) <= TOL_M
    print(f"\ntakeoff_and_land: peak {truth.peak_m():.2f} m (MIS_TAKEOFF_ALT {tkoff:g}), landed and disarmed")


def test_telemetry_takeoff_and_land(px4, tmp_path):
    truth, proc, log = run(px4, tmp_path, "telemetry_takeoff_and_land")
    try:
        wait_alt(px4, 10.0, "set_takeoff_altitude(10) and takeoff")
        finished(px4, proc, log, 120.0)  # it ends once MAVSDK's in_air goes false
        px4.client.wait_landed(vehicle_s=30.0)
    finally:
        stop(proc)
        truth.close()
    assert abs(truth.peak_m() - 10.0) <= TOL_M and px4.client.state.true_alt_m < 0.3
    out = log.read_text()
    assert "Flight mode: TAKEOFF" in out and "Flight mode: HOLD" in out and "Flight mode: LAND" in out, out[-2000:]
    print(f"\ntelemetry_takeoff_and_land: peak {truth.peak_m():.2f} m; MAVSDK saw TAKEOFF, HOLD, LAND")


def test_goto_climbs_to_home_plus_20(px4, tmp_path):
    truth, proc, log = run(px4, tmp_path, "goto")
    try:
        wait_alt(px4, 20.0, "goto_location(home AMSL + 20 m)", hold_s=3.0)
        assert proc.poll() is None, "goto ends with an endless loop: it must still run"
    finally:
        stop(proc)
        truth.close()
    land(px4)
    assert abs(truth.peak_m() - 20.0) <= TOL_M
    print(f"\ngoto: peak {truth.peak_m():.2f} m (home + 20 m), held 3 s; the test ended its loop and landed")


def test_offboard_velocity_ned_vertical_parts(px4, tmp_path):
    truth, proc, log = run(px4, tmp_path, "offboard_velocity_ned")
    try:
        finished(px4, proc, log, 120.0)
    finally:
        stop(proc)
        truth.close()
    out = log.read_text()
    assert "Starting offboard mode failed" not in out, out[-2000:]
    land(px4)
    # Judged on vehicle time only (rates and a hold's length), so a loaded machine that holds the pace less well
    # than SPEED·WARP (the example's legs then last fewer vehicle seconds) judges the same flight.
    alts, trace = truth.alts, [(round(t, 1), round(a, 2)) for t, a in truth.alts[::20]]
    peak = max(a for _, a in alts)
    t_up, a_up = next((t, a) for t, a in alts if a >= 2.0)  # past the climb's first metres (its acceleration)
    t_top = next(t for t, a in alts if a >= peak - 0.3)  # the climb's end
    rate_up = (peak - 0.3 - a_up) / (t_top - t_up)
    assert 1.6 < rate_up < 2.3, ("Go up 2 m/s", rate_up, trace)
    # The four lateral legs and the turn (18 s of the example's) hold the altitude, until "Go down 1 m/s".
    t_down = next(t for t, a in alts if t > t_top and a < peak - 1.0)
    level = truth.between(t_top + 2.0, t_down - 2.0)
    assert t_down - t_top >= 9.0 * SPEED, ("the level legs' length", t_top, t_down, trace)
    assert max(level) - min(level) < 0.5, (min(level), max(level), t_top, t_down, trace)
    low = min(a for t, a in alts if t > t_down)
    t_low = next(t for t, a in alts if t > t_down and a <= low + 0.3)
    rate_down = (peak - 1.0 - (low + 0.3)) / (t_low - t_down)
    assert 0.75 < rate_down < 1.25, ("Go down 1 m/s", rate_down, trace)
    print(
        f"\noffboard_velocity_ned: up at {rate_up:.2f} m/s to {peak:.2f} m, level {min(level):.2f}..{max(level):.2f} m"
        f" for {t_down - t_top:.1f} s, down at {rate_down:.2f} m/s to {low:.2f} m"
    )


def test_mission_raw_uploads(px4, tmp_path):
    truth, proc, log = run(px4, tmp_path, "mission_raw")
    try:
        finished(px4, proc, log, 60.0)
    finally:
        stop(proc)
        truth.close()
    assert "-- Done" in log.read_text()
    c = px4.client
    c.conn.mav.mission_request_list_send(px4.sysid, 1, 0)
    count = c.recv(("MISSION_COUNT",), timeout_s=5.0)
    assert count is not None and count.count == 2
    print("\nmission_raw: its two waypoints uploaded (MISSION_COUNT 2)")


def test_mission_takes_off_without_a_takeoff_item_and_returns(px4, tmp_path):
    truth, proc, log = run(px4, tmp_path, "mission")
    try:
        wait_alt(px4, 25.0, "the mission's 25 m, from the ground with no takeoff item", hold_s=1.0)
        finished(px4, proc, log, 240.0)  # it ends once MAVSDK's in_air goes false: RTL landed
        px4.client.wait_landed(vehicle_s=30.0)
    finally:
        stop(proc)
        truth.close()
    assert abs(truth.peak_m() - 25.0) <= TOL_M and px4.client.state.true_alt_m < 0.3
    print(f"\nmission: peak {truth.peak_m():.2f} m, RTL landed at home")


def test_failure_injection_gps_off_in_flight(px4, tmp_path):
    truth, proc, log = run(px4, tmp_path, "failure_injection")
    try:
        tkoff = SPECS["TKOFF_ALT"].default
        wait_alt(px4, tkoff + 20.0, "goto_location(position + 20 m)", hold_s=1.0, vehicle_s=120.0)
        finished(px4, proc, log, 120.0)
    finally:
        stop(proc)
        truth.close()
    land(px4)
    # The GPS back (FAILURE_TYPE_OK; the example turned injection off again at its end), so a test after this one
    # arms: PX4's pre-arm checks want a fix. SYS_FAILURE_EN is an INT32: the client sends it bytewise, as PX4 wants.
    c = px4.client
    assert c.param_get("SYS_FAILURE_EN") == 0.0
    assert c.param_set("SYS_FAILURE_EN", 1) == 1.0
    c.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OK, 0)
    assert c.param_set("SYS_FAILURE_EN", 0) == 0.0
    c.wait_ready(vehicle_s=30.0)
    assert 3 in truth.fixes and truth.fixes[-1] < 3, "the GPS was not seen failing"
    print(f"\nfailure_injection: peak {truth.peak_m():.2f} m; GPS fix {truth.fixes[0]} -> {truth.fixes[-1]}")
