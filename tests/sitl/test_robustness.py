"""Issue 3: determinism, restarts of either process, several instances, pacing."""

import os
import select
import signal
import socket
import subprocess
import sys
import time

import pytest

from autopilot.wire.instance import BASE_TCP_PORT, ports
from gcs_scripts.client import VehicleClient
from sim_bridge.sitl.instances import claim_instances
from sim_bridge.sitl.pytest_plugin import FIRST_TEST_INSTANCE, claim_instance
from tests.sitl.test_zygote import fly

pytestmark = pytest.mark.sitl

SCRIPT = "arm@2,takeoff:10@2.5,alt:6@15,land@22"


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (the launcher's children, and those its fork server started)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/task/{p}/children") as fh:
                kids = [int(x) for x in fh.read().split()]
        except OSError:
            continue
        out += kids
        todo += kids
    return out


def command_words(pid: int) -> list[bytes]:
    """A process's command line, word by word (a fork of the fork server shows it as one string)."""
    with open(f"/proc/{pid}/cmdline", "rb") as fh:
        return fh.read().replace(b"\0", b" ").split()


def run_scripted(sitl_factory, seed):
    v = sitl_factory(seed=seed, sim_args=["--duration", "40"], autopilot_args=["--script", SCRIPT], connect=False)
    v.proc.procs["sim"].wait(timeout=120)
    v.close()
    # Each run boots from the same table: the hover throttle it learnt, saved at disarm (MOT_HOVER_LEARN 2), would
    # be the next run's on this instance.
    (v.proc.state_dir / "params.json").unlink(missing_ok=True)
    return v.truth_csv.read_text()


def test_same_seed_gives_bit_identical_truth(sitl_factory):
    a = run_scripted(sitl_factory, 5)
    b = run_scripted(sitl_factory, 5)
    c = run_scripted(sitl_factory, 6)
    rows = a.splitlines()
    assert len(rows) == 4001  # header + 40 s at 100 Hz
    alts = [float(r.split(",")[1]) for r in rows[1:]]
    assert max(alts) > 9.5  # it really flew
    assert a == b
    assert a != c  # the seed matters: the comparison can fail


def test_sim_killed_mid_flight_autopilot_reports_resets_continues(sitl):
    c = sitl.client
    c.wait_ready()
    c.arm()
    c.takeoff(5.0)
    c.wait_altitude(5.0, 0.5, 1.0, vehicle_s=30.0)
    sitl.stop_sim(kill=True)
    c.wait(lambda s: any("Sim link lost" in t for t in s.texts), vehicle_s=1e9, what="sim lost text", wall_s=10.0)
    sitl.start_sim()
    c.wait(lambda s: any("Sim restarted" in t for t in s.texts), vehicle_s=1e9, what="restart text", wall_s=10.0)
    t_restart = c.state.time_s
    # The vehicle keeps running: its clock goes on and it flies again to its target from the new sim's ground.
    c.wait_altitude(5.0, 0.5, 2.0, vehicle_s=40.0, truth=True)
    assert c.state.time_s > t_restart


def test_autopilot_killed_sim_waits_then_serves_new_one(sitl):
    c = sitl.client
    c.wait_ready()
    t_before = c.state.time_s
    sitl.stop_autopilot(kill=True)
    sitl.start_autopilot()
    c2 = VehicleClient(sitl.urls["tcp"], timeout_s=20.0).connect()
    try:
        # The new autopilot gets frames: it zeroes its baro and passes the pre-arm checks, then flies.
        c2.wait_ready(vehicle_s=20.0)
        c2.arm()
        c2.takeoff(3.0)
        c2.wait_altitude(3.0, 0.3, 2.0, vehicle_s=30.0, truth=True)
        assert c2.state.time_s > t_before  # the sim's clock went on; nothing restarted from zero
    finally:
        c2.close()
    assert sitl.proc.dead() == []


def test_three_instances_with_vtol_sitl(tmp_path):
    # Three consecutive free instances from the tests' first on: a vehicle of the user's (or another checkout's
    # suite) may hold instance 0.
    locks = claim_instances(3, FIRST_TEST_INSTANCE)
    base = locks[0][0]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sim_bridge.sitl",
            "--instances",
            "3",
            "--first-instance",
            str(base),
            "--speed",
            "20",  # paced: three vehicles and their clients share two cores
            # The client arms, then sends the takeoff; one that lags on a loaded machine (its socket holds seconds of
            # telemetry) sends it seconds of vehicle time later, and a vehicle armed that long disarms itself.
            "--autopilot-arg=--param",
            "--autopilot-arg=DISARM_DELAY=0",
            "--log-dir",
            str(tmp_path / "logs"),
            "--state-dir",
            str(tmp_path / "state"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    clients = []
    try:
        for i in range(3):
            # Each on its vehicle's TCP port, which holds the vehicle's clock while the client has not read what it
            # was sent: on a loaded machine a UDP client fell seconds behind, a COMMAND_ACK came after its resend,
            # and the vehicle, armed twice, had disarmed itself before the takeoff.
            cl = VehicleClient(f"tcp:127.0.0.1:{BASE_TCP_PORT + 10 * (base + i)}", timeout_s=20.0).connect()
            clients.append(cl)
            assert cl.sysid == base + i + 1
        for cl, alt in zip(clients, (4.0, 6.0, 8.0)):
            cl.wait_ready()
            cl.arm()
            cl.takeoff(alt)
        for cl, alt in zip(clients, (4.0, 6.0, 8.0)):
            cl.wait_altitude(alt, 0.3, 2.0, vehicle_s=40.0, truth=True)
        assert proc.poll() is None
    finally:
        for cl in clients:
            cl.close()
        proc.terminate()
        out, _ = proc.communicate(timeout=15)
        for _i, fh in locks:
            fh.close()
    assert proc.returncode == 0, out
    for i in range(3):
        assert f"instance {base + i}: sysid {base + i + 1}" in out


def test_speed_factor_paces_lockstep(sitl_factory):
    """--speed 10: 3 s of sim time cannot take less than 0.3 s of wall time (pacing is a lower bound)."""
    v = sitl_factory(speed=10.0, sim_args=["--duration", "3"], connect=False)
    t0 = time.monotonic()
    v.proc.procs["sim"].wait(timeout=60)
    wall = time.monotonic() - t0
    assert wall >= 0.3 * 0.95
    v.close()
    assert "stopped at t = 3.00 s" in v.proc.logs["sim"].read_text()


def test_a_paced_flight_logs_what_a_flat_out_one_logs(tmp_path):
    """At half real time two ticks take 40 ms of wall time, longer than the event queue's 20 ms: its STATUSTEXTs still
    go out on their ticks (a wall-clock flush between ticks would log one a tick early). The HEARTBEAT is left out:
    below real time it also goes out once a wall second, as DESIGN.md asks."""
    flat, paced = fly(tmp_path / "flat", 2.5, 0.0), fly(tmp_path / "paced", 2.5, 0.5)
    assert flat[1] == paced[1]
    beats = [[r for r in rows if "'HEARTBEAT'" in r[1]] for rows in (flat[2], paced[2])]
    assert len(beats[0]) == 2 and len(beats[1]) >= 3  # at 1 and 2 s of vehicle time; and ~5 s of wall time
    texts = [r for r in flat[2] if "'STATUSTEXT'" in r[1]]
    assert len(texts) >= 4 and texts[0][0] > 0.0  # arming and take-off say so: the comparison has texts to place
    assert [r for r in flat[2] if r not in beats[0]] == [r for r in paced[2] if r not in beats[1]]


def test_vtol_sitl_exits_nonzero_when_a_child_dies(tmp_path):
    i, lock = claim_instance(1, 9)
    locks = [(i, lock)]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sim_bridge.sitl",
            "--first-instance",
            str(i),
            "--speed",
            "1",
            "--log-dir",
            str(tmp_path / "logs"),
            "--state-dir",
            str(tmp_path / "state"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        cl = VehicleClient(f"udpin:127.0.0.1:{14550 + 10 * i}", timeout_s=20.0).connect()  # up and running
        cl.close()
        sims = [pid for pid in descendants(proc.pid) if b"sim_bridge.sim" in command_words(pid)]
        assert len(sims) == 1
        os.kill(sims[0], signal.SIGKILL)
        out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for _i, fh in locks:
            fh.close()
    assert proc.returncode == 1
    assert f"sim of instance {i} exited with code -9" in out


def test_vtol_sitl_first_free_skips_a_held_instance_and_refuses_a_busy_one(tmp_path):
    # Two consecutive instances claimed, so no other vehicle is on the second: a test run holds the first (--first-free
    # must pass it by), and the second's sim port is taken (its claim given back, so only the port refuses it).
    (held, lock), (after, next_lock) = claim_instances(2, 1, 8)
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        busy.bind(("127.0.0.1", ports(after)["sim"]))
    finally:
        next_lock.close()
    cmd = [
        sys.executable,
        "-m",
        "sim_bridge.sitl",
        "--speed",
        "1",
        "--log-dir",
        str(tmp_path / "logs"),
        "--state-dir",
        str(tmp_path / "state"),
    ]
    try:
        refused = subprocess.run(cmd + ["--first-instance", str(held + 1)], capture_output=True, text=True, timeout=60)
        assert refused.returncode == 2 and f"instance {held + 1}: its sim port" in refused.stderr
        proc = subprocess.Popen(
            cmd + ["--first-instance", str(held), "--first-free"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            assert select.select([proc.stdout], [], [], 60.0)[0], "vtol-sitl printed nothing within 60 s"
            first = proc.stdout.readline()  # the announcement, printed once the vehicle is started
        finally:
            proc.terminate()
            out, _ = proc.communicate(timeout=15)
    finally:
        busy.close()
        lock.close()
    took = int(first.split(":")[0].split()[1])
    assert took > held + 1 and first.startswith(f"instance {took}: sysid {took + 1}; MAVProxy"), first + out
