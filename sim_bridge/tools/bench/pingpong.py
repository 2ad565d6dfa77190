"""The ceiling: a bare two-process UDP ping-pong of the sim link's two messages, packed and parsed by pymavlink
on both sides, or with the SITL's own framers (``fast``); pinned and busy-waiting as a lockstep pair is."""

from __future__ import annotations

import functools
import json
import os
import socket
import subprocess
import sys
import time

from autopilot.core.model import GRAVITY_MPS2


def _waiter(sock: socket.socket, spin_us: int):
    """wait() for ``sock`` to be readable as a lockstep end waits: SpinWait, then poll() (10 s at most)."""
    import select

    from autopilot.wire.spin import SpinWait

    poller = select.poll()
    poller.register(sock, select.POLLIN)
    spin, poll_now = SpinWait(spin_us * 1e-6, time.perf_counter), functools.partial(poller.poll, 0)

    def wait() -> None:
        if not (spin.wait(poll_now) or poller.poll(10_000)):
            raise TimeoutError("ping-pong: no datagram for 10 s")

    return wait


def _sim_state_at_rest(out, alt_m: float, home_lat: float, home_lon: float):
    """SIM_STATE of a vehicle at rest at ``alt_m`` over home: quaternion (1, 0, 0, 0), attitude, x/y acceleration
    and gyros 0, zacc = -g (accel + g with no acceleration), lat, lon, alt, std devs and vn, ve 0, vd -0.1. Positional,
    as a pymavlink sim packs it each tick (keyword arguments would cost the ceiling it measures)."""
    return out.sim_state_encode(
        1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -GRAVITY_MPS2, 0.0, 0.0, 0.0, home_lat, home_lon, alt_m,
        0.0, 0.0, 0.0, 0.0, -0.1,
    )  # fmt: skip


def _sim_socket() -> tuple[socket.socket, tuple]:
    """The sim side's socket, its port printed for the other side, and the other side's address (its hello)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(10.0)
    print(sock.getsockname()[1], flush=True)
    _, peer = sock.recvfrom(65535)  # the autopilot side's hello
    sock.setblocking(False)
    return sock, peer


def pingpong_sim(steps: int, warmup: int, fast: bool, spin_us: int = 0) -> None:
    """The sim's side: pack the sensor frame, send it, wait for and parse the reply (pymavlink, or the SITL's
    own hand framer with ``fast``)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from autopilot.wire.instance import HOME_LAT_DEG, HOME_LON_DEG, SIM_SYSID
    from autopilot.wire.simlink import SimCodec

    out, inp = mavlink.MAVLink(None, srcSystem=SIM_SYSID, srcComponent=1), mavlink.MAVLink(None)
    inp.robust_parsing = True
    fast_codec = SimCodec()
    sock, peer = _sim_socket()
    wait = _waiter(sock, spin_us)

    def recv() -> bytes:
        wait()
        return sock.recv(65535)

    def fast_step(t_ms: int, alt: float, press: float) -> None:
        sock.sendto(fast_codec.sensor_frame(t_ms, press, 15.0, alt, 0.1, 0.0), peer)
        while not any(kind == "actuator" and t == t_ms * 1000 for kind, t, _u in fast_codec.parse(recv())):
            pass

    def pymavlink_step(t_ms: int, alt: float, press: float) -> None:
        sp = out.scaled_pressure_encode(t_ms, press, 0.0, 1500)
        sock.sendto(_sim_state_at_rest(out, alt, HOME_LAT_DEG, HOME_LON_DEG).pack(out) + sp.pack(out), peer)
        while True:
            msgs = inp.parse_buffer(recv()) or []
            if any(m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == t_ms * 1000 for m in msgs):
                break

    step = fast_step if fast else pymavlink_step
    t0 = 0.0
    for k in range(warmup + steps):
        if k == warmup:
            t0 = time.perf_counter()
        step(k * 10, 1.0 + k * 1e-4, 1013.0 - k * 1e-5)
    wall = time.perf_counter() - t0
    sock.sendto(b"", peer)  # tell the other side to stop
    print(json.dumps({"steps": steps, "wall_s": wall, "steps_per_s": steps / wall}), flush=True)


def pingpong_autopilot(port: int, fast: bool, spin_us: int = 0) -> None:
    """The autopilot's side: parse the frame, pack and send HIL_ACTUATOR_CONTROLS (pymavlink, or with ``fast``
    the sim-link format of the wire package that the autopilot's SimLink reads and answers with)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from autopilot.wire.framing import split_v2
    from autopilot.wire.simlink import SCALED_PRESSURE, SENSOR_MSGS, actuator_frame

    out, inp = mavlink.MAVLink(None, srcSystem=1, srcComponent=1), mavlink.MAVLink(None)
    inp.robust_parsing = True
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    addr = ("127.0.0.1", port)
    wait = _waiter(sock, spin_us)
    sock.sendto(b"hello", addr)
    seq = 0
    while True:
        try:
            wait()
        except TimeoutError:
            return
        try:
            data = sock.recv(65535)
        except BlockingIOError:
            continue
        if not data:
            return
        if fast:
            for msgid, fields, _start, _end in split_v2(data, SENSOR_MSGS) or ():
                if msgid == SCALED_PRESSURE:
                    sock.sendto(actuator_frame(seq, 1, 1, fields[0] * 1000, 0.9, True), addr)
                    seq = (seq + 1) & 0xFF
            continue
        for m in inp.parse_buffer(data) or []:
            if m.get_type() == "SCALED_PRESSURE":
                controls = [0.9] + [0.0] * 15
                sock.sendto(out.hil_actuator_controls_encode(m.time_boot_ms * 1000, controls, 0, 1).pack(out), addr)


def run_pingpong(steps: int, cores: dict[str, int], fast: bool = False, warmup: int = 500, spin_us: int = 0) -> dict:
    """Both sides as processes pinned to ``cores`` ({"sim": c, "autopilot": c}) and busy-waiting with ``spin_us``,
    as the launcher runs a lockstep pair."""
    cpus = sorted(os.sched_getaffinity(0))
    me = [sys.executable, "-m", "sim_bridge.tools.bench"]
    flag = (["--pingpong-fast"] if fast else []) + ["--pingpong-spin-us", str(spin_us)]
    sim = subprocess.Popen(
        me + ["--pingpong-sim", str(steps), "--pingpong-warmup", str(warmup)] + flag,
        stdout=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    ap = None
    try:
        if len(cpus) > 1:
            os.sched_setaffinity(sim.pid, {cores["sim"]})
        port = int(sim.stdout.readline())
        ap = subprocess.Popen(me + ["--pingpong-autopilot", str(port)] + flag, stdin=subprocess.DEVNULL)
        if len(cpus) > 1:
            os.sched_setaffinity(ap.pid, {cores["autopilot"]})
        out, _ = sim.communicate(timeout=300)
        res = json.loads(out.strip().splitlines()[-1])
        return {"steps_per_s": res["steps_per_s"], "speedup": res["steps_per_s"] / 100.0}
    finally:
        for p in (sim, ap):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
