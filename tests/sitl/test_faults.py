"""Issue 6: lossy links, malformed input floods, SIGKILL during parameter writes."""

import json
import math
import os
import signal
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.core.params import SPECS
from gcs_scripts.client import VehicleClient
from gcs_scripts.errors import CommandError
from sim_bridge.sitl.launcher import Instance
from sim_bridge.sitl.pytest_plugin import claim_instance
from sim_bridge.tools.fault_proxy import FaultProxy, Faults

pytestmark = pytest.mark.sitl


def free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_gcs_link_with_loss_duplicates_and_reordering(sitl_factory):
    client_port = free_udp_port()
    proxy = FaultProxy(
        ("127.0.0.1", 0), ("127.0.0.1", client_port), Faults(drop_pct=10, duplicate_pct=5, reorder_pct=5), seed=11
    ).start()
    try:
        # Paced at 3x: a lost ACK is retried after 1 s of wall time, and DISARM_DELAY (10 s of vehicle time)
        # must not run out between an arm and a takeoff that needed retries.
        # The fixture's own client is not connected: an idle TCP client would hold the clock (lossless lockstep)
        # while this one, on the lossy link, waits for its ACKs on the wall clock.
        sitl_factory(speed=3.0, autopilot_args=["--gcs", f"udpout:127.0.0.1:{proxy.listen_addr[1]}"], connect=False)
        c = VehicleClient(f"udpin:127.0.0.1:{client_port}", timeout_s=20.0).connect()
        try:
            c.wait_ready()
            c.arm()
            try:
                c.takeoff(5.0)
            except CommandError as exc:
                # The first ACK lost or overtaken: a retry or a duplicate found it climbing ("already flying", a text
                # the link may lose too): denied, and the climb below is the proof that the first try took.
                if exc.result != M.MAV_RESULT_DENIED:
                    raise
            c.wait_altitude(5.0, 0.3, 2.0, vehicle_s=40.0)
            c.land()
            c.wait_landed(vehicle_s=60.0)
        finally:
            c.close()
        st = proxy.stats()
        # The vehicle's side carries thousands of datagrams, ours a few dozen (commands, heartbeats).
        assert st["a_to_b"]["dropped"] > 0 and st["b_to_a"]["received"] > 5
        assert st["a_to_b"]["duplicated"] > 0 and st["a_to_b"]["reordered"] > 0
    finally:
        proxy.stop()


SCRIPT = "arm@2,takeoff:8@2.5,alt:5@8,land@12"


def scripted_truth(sitl_factory, via_proxy):
    proxy = None
    instance, lock = claim_instance()
    lock.close()
    args = ["--script", SCRIPT]
    if via_proxy:
        sim_port = 4560 + 10 * instance
        proxy = FaultProxy(("127.0.0.1", 0), ("127.0.0.1", sim_port), Faults(drop_pct=5), seed=3).start()
        args += ["--sim", f"127.0.0.1:{proxy.listen_addr[1]}"]
    try:
        v = sitl_factory(instance=instance, seed=9, sim_args=["--duration", "18"], autopilot_args=args, connect=False)
        v.proc.procs["sim"].wait(timeout=240)
        v.close()
        return v.truth_csv.read_text(), (proxy.stats() if proxy else None)
    finally:
        if proxy:
            proxy.stop()


def test_sim_link_loss_in_lockstep_leaves_trajectory_unchanged(sitl_factory):
    clean, _ = scripted_truth(sitl_factory, False)
    lossy, stats = scripted_truth(sitl_factory, True)
    assert stats["a_to_b"]["dropped"] > 50 and stats["b_to_a"]["dropped"] > 50
    assert len(clean.splitlines()) == 1801
    assert lossy == clean


# -- malformed input ---------------------------------------------------------------------------------------

HOSTILE = [math.nan, math.inf, -math.inf, 1e38, -1e38, 2.0**31]


def malformed_frames(n, seed, for_sim=False):
    """Garbage, bad CRC, truncated frames, unknown ids, and well-formed hostile messages."""
    rng = np.random.default_rng(seed)
    mav = M.MAVLink(None, srcSystem=200, srcComponent=190)
    cmds = [400, 22, 176, 186, 192, 511, 512, 520, 241, 42424]
    out = []
    for k in range(n):
        kind = k % 6
        if kind == 0:
            out.append(rng.integers(0, 256, int(rng.integers(1, 280)), dtype=np.uint8).tobytes())
            continue
        p = [HOSTILE[i] for i in rng.integers(0, len(HOSTILE), 7)]  # one draw (rng.choice per value: most of the test)
        if for_sim:
            msg = mav.hil_actuator_controls_encode(int(rng.integers(0, 2**40)), [p[0]] * 16, 0, 1)
        elif k % 4 == 0:
            msg = mav.param_set_encode(
                1 if k % 8 else 99, 1, b"ALT_KP" if k % 3 else b"NOPE\xff", p[1], M.MAV_PARAM_TYPE_REAL32
            )
        elif k % 4 == 1:
            msg = mav.command_long_encode(int(rng.integers(0, 3)), 1, int(rng.choice(cmds)), 0, *p)
        elif k % 4 == 2:
            msg = mav.set_position_target_local_ned_encode(0, 0, 1, M.MAV_FRAME_LOCAL_NED, 0, *p, *p[:4])
        else:
            msg = mav.file_transfer_protocol_encode(0, 0, 1, list(rng.integers(0, 256, 251, dtype=np.uint8)))
        buf = bytearray(msg.pack(mav))
        if kind == 1:
            buf[-1] ^= 0xFF  # bad CRC
        elif kind == 2:
            buf = buf[: int(rng.integers(1, len(buf)))]  # truncated
        elif kind == 3:
            buf[7] = 0x7B  # unknown message id (low byte)
            buf[8] = 0x3A
        out.append(bytes(buf))
    return out


def rss_kb(pid):
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def test_100k_malformed_frames_to_each_process(sitl_factory):
    udp_port = free_udp_port()
    v = sitl_factory(autopilot_args=["--gcs", f"udpin:127.0.0.1:{udp_port}"])
    c = v.client
    c.wait_ready()
    c.arm()
    c.takeoff(6.0)
    c.wait_altitude(6.0, 0.3, 1.0, vehicle_s=40.0)
    pids = {w: p.pid for w, p in v.proc.procs.items()}
    rss0 = {w: rss_kb(pid) for w, pid in pids.items()}
    t0 = c.state.time_s
    n = 100_000
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tcp = socket.create_connection(("127.0.0.1", v.proc.ports["tcp"]), timeout=5)
    sent_wall = time.monotonic()
    for i, frame in enumerate(malformed_frames(n, 1)):
        udp.sendto(frame, ("127.0.0.1", udp_port))
        if i % 2 == 0:
            tcp.sendall(frame)
        if i % 500 == 0:
            c.pump()  # keep our own client's socket drained, and the GCS heartbeat going
    for i, frame in enumerate(malformed_frames(n, 2, for_sim=True)):
        udp.sendto(frame, ("127.0.0.1", v.proc.ports["sim"]))
        if i % 500 == 0:
            c.pump()
    rate = 2 * n / (time.monotonic() - sent_wall)
    tcp.close()
    udp.close()
    # Both processes alive; the vehicle still flies its hold; its clock kept going through the flood.
    assert v.proc.dead() == []
    c.wait_altitude(6.0, 0.3, 3.0, vehicle_s=30.0, truth=True)
    assert c.state.time_s > t0 + 3.0
    assert c.state.armed and c.state.mode == "GUIDED"
    for w, pid in pids.items():
        assert rss_kb(pid) - rss0[w] < 30_000, f"{w} grew by {rss_kb(pid) - rss0[w]} kB"
    print(
        f"flood: {2 * n} frames at {rate:.0f} frames/s; RSS growth kB:",
        {w: rss_kb(pid) - rss0[w] for w, pid in pids.items()},
    )
    assert c.param_get("ALT_KP") == pytest.approx(0.5)


# -- SIGKILL during parameter writes -----------------------------------------------------------------------


def test_sigkill_during_param_set_burst_never_corrupts_the_file(tmp_path):
    instance, lock = claim_instance()
    state = tmp_path / "state"
    rng = np.random.default_rng(4)
    try:
        for _round in range(20):
            inst = Instance(instance, tmp_path / "logs", state, autopilot_args=["--no-tlog"])
            inst.start(("autopilot",))
            sock = None
            deadline = time.monotonic() + 10
            while sock is None:
                try:
                    sock = socket.create_connection(("127.0.0.1", inst.ports["tcp"]), timeout=1)
                except OSError:
                    if time.monotonic() > deadline:
                        raise
                    inst.procs["autopilot"].poll()
                    time.sleep(0.02)  # retrying a connect to a process still starting, not synchronising
            mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
            names = ["ALT_KP", "ALT_KD", "TKOFF_ALT", "LAND_SPEED"]
            burst = int(rng.integers(200, 400))
            kill_after = int(rng.integers(1, burst // 2))  # echoes seen before the kill: mid-burst
            for k in range(burst):
                name = names[k % len(names)]
                spec = SPECS[name]
                value = float(rng.uniform(spec.min, spec.max))
                sock.sendall(
                    mav.param_set_encode(instance + 1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32).pack(mav)
                )
            echoes, parser = 0, M.MAVLink(None)
            sock.settimeout(5)
            while echoes < kill_after:
                for m in parser.parse_buffer(sock.recv(65535)) or []:
                    echoes += m.get_type() == "PARAM_VALUE"
            os.kill(inst.procs["autopilot"].pid, signal.SIGKILL)
            inst.procs["autopilot"].wait(5)
            sock.close()
            path = state / "params.json"
            if path.exists():
                data = json.loads(path.read_text())
                assert set(data["values"]) <= set(SPECS)
                for name, value in data["values"].items():
                    assert SPECS[name].min <= value <= SPECS[name].max
            leftovers = [p for p in state.iterdir() if p.name != "params.json"]
            assert all(p.name.endswith(".tmp") for p in leftovers)
        assert (state / "params.json").exists(), "20 bursts and nothing was ever saved"
    finally:
        lock.close()
