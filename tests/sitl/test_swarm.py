"""Issue 23: a swarm of more than 10 vehicles from one vtol-sitl, each on its documented ports."""

import re
import select
import subprocess
import sys
import time

import pytest

from autopilot.wire.instance import ports
from gcs_scripts.client import VehicleClient
from sim_bridge.sitl.pytest_plugin import FIRST_TEST_INSTANCE

pytestmark = [pytest.mark.sitl, pytest.mark.slow]  # 24 processes to start

COUNT = 12  # from the tests' first instance (11) this passes instance 20 by
LINE = re.compile(r"instance (\d+): sysid (\d+); MAVProxy --master=udpin:[\d.]+:(\d+); .* TCP tcp:[\d.]+:(\d+);")


def read_announcements(proc, count: int, wall_s: float) -> list[re.Match]:
    """The first ``count`` vehicle lines vtol-sitl prints (one per vehicle, once it is started)."""
    found: list[re.Match] = []
    deadline = time.monotonic() + wall_s
    while len(found) < count:
        left = deadline - time.monotonic()
        assert left > 0 and select.select([proc.stdout], [], [], left)[0], f"vtol-sitl announced only {found}"
        line = proc.stdout.readline()
        assert line, f"vtol-sitl ended after {found}"
        if m := LINE.match(line):
            found.append(m)
    return found


def test_twelve_vehicles_each_answer_on_their_documented_tcp_port(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge.sitl", "-n", str(COUNT), "--first-instance", str(FIRST_TEST_INSTANCE)]
        + ["--first-free", "--speed", "1", "--log-dir", str(tmp_path / "logs"), "--state-dir", str(tmp_path / "s")],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    heard = {}
    try:
        lines = read_announcements(proc, COUNT, wall_s=120.0)
        numbers = [int(m[1]) for m in lines]
        assert len(set(numbers)) == COUNT and 20 not in numbers and numbers == sorted(numbers)
        for m, i in zip(lines, numbers):
            assert (int(m[2]), int(m[3]), int(m[4])) == (i + 1, ports(i)["qgc"], ports(i)["tcp"])  # as documented
        all_ports = [p for i in numbers for p in ports(i).values()]
        assert len(set(all_ports)) == len(all_ports)
        for i in numbers:
            cl = VehicleClient(f"tcp:127.0.0.1:{ports(i)['tcp']}", timeout_s=60.0).connect()  # its HEARTBEAT
            heard[i] = cl.sysid
            cl.close()
        assert proc.poll() is None
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
    assert heard == {i: i + 1 for i in numbers}, out
    assert proc.returncode == 0, out
