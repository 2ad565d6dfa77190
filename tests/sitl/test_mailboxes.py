"""A spinning lockstep pair passes its frames and replies through shared memory (autopilot/wire/shm.py): the same
flight, the same .tlog, an injected failure on the same tick, as the same pair over UDP (``VTOL_SIM_SHM=off``)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from autopilot.wire.dialect import MAV
from autopilot.wire.shm import ENV
from sim_bridge.sitl.launcher import SPIN_US, Instance
from sim_bridge.sitl.pytest_plugin import claim_instance
from sim_bridge.tools.bench.harness import SIM_SUMMARY_RE, json_line
from tests.sitl.test_zygote import tlog_content

pytestmark = pytest.mark.sitl

FLIGHT_S = 15.0
SCRIPT = f"arm@1,takeoff:5@1.5,failure:{MAV.FAILURE_UNIT_SENSOR_GPS}:{MAV.FAILURE_TYPE_OFF}@6,alt:3@8"


def fly(root: Path) -> tuple[dict, bytes, list]:
    """A seeded spinning lockstep flight with a GPS failure injected: the sim's summary, the truth, the tlog."""
    index, lock = claim_instance()
    truth = root / "truth.csv"
    inst = Instance(index, root / "logs", root / "state", spin_us=SPIN_US, pin=True,
                    sim_args=["--duration", f"{FLIGHT_S:g}", "--truth-csv", str(truth)],
                    autopilot_args=["--script", SCRIPT, "--param", "SIM_FAIL_EN=1"])  # fmt: skip
    assert inst.spinning
    try:
        inst.start()
        assert inst.procs["sim"].wait(120) == 0, inst.tail("sim")
    finally:
        inst.stop()
        lock.close()
    (tlog,) = (root / "logs").glob("*.tlog")
    return json_line(SIM_SUMMARY_RE, inst.logs["sim"], "sim summary"), truth.read_bytes(), tlog_content(tlog)


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="a spinning pair needs two cores")
def test_a_spinning_pair_flies_through_shared_memory_as_over_udp(tmp_path, monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    boxed = fly(tmp_path / "boxed")
    monkeypatch.setenv(ENV, "off")
    udp = fly(tmp_path / "udp")
    ticks = boxed[0]["ticks"]
    assert ticks == FLIGHT_S * 100 and boxed[0]["mailbox_frames"] >= ticks - 1  # all but the first: by UDP
    assert udp[0]["mailbox_frames"] == 0
    assert boxed[1] == udp[1]  # the truth, bit for bit: the failure landed on the same tick
    assert len(boxed[2]) > 1000 and boxed[2] == udp[2]  # every message the autopilot sent and logged
    (sim_log,) = (tmp_path / "boxed" / "logs").glob("sim*.log")
    assert "t = 6.00 s: failure unit 4 OFF" in sim_log.read_text()  # forwarded ahead of the reply, at its tick
