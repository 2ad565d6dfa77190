"""Issue 23, lossless lockstep: in lockstep at full speed a client of the vehicle's TCP port and an opted-in UDP client
(``--gcs-sync``) receive every message the vehicle's .tlog shows was sent to them, in order, however slowly they
read; a client that stops reading holds the clock only until its timeout, and the vehicle says so.

The clients here are plain sockets and pymavlink's parser, so nothing of the project's client is assumed: the TCP one
reads a few KiB at a time, slower than a full-speed vehicle writes; the UDP one keeps Linux's default receive buffer
(208 KiB), answers the vehicle's TIMESYNC requests as MAVLink asks, and stops reading now and then for longer than
that buffer lasts. ``VTOL_LOSSLESS_FLIGHT_S`` sets the flight's length (vehicle s; 600 for the issue's 10 minutes).
"""

from __future__ import annotations

import os
import re
import socket
import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.sitl.pytest_plugin import SitlVehicle, claim_instance

pytestmark = pytest.mark.sitl

FLIGHT_S = float(os.environ.get("VTOL_LOSSLESS_FLIGHT_S", "60"))
SCRIPT = "arm@2,takeoff:10@3,alt:5@20,land@35"
TCP_CHUNK_BYTES = 4096  # the slow TCP client reads this much at a time...
TCP_READ_PAUSE_S = 0.05  # ...and then does something else for this long (load, not synchronisation)
UDP_BURST = 1500  # the UDP client stops reading after this many datagrams...
UDP_BUSY_S = 0.5  # ...for this long: at full speed the vehicle sends more than a default buffer holds meanwhile


def key(buf) -> bytes:
    """A MAVLink 2 frame without its link's numbering (sequence number, CRC): message id and payload."""
    buf = bytes(buf)
    assert buf[0] == 0xFD and not buf[2] & 1, "unsigned MAVLink 2 expected"
    return buf[1:2] + buf[7:-2]


def sent_to_ground_stations(tlog, sysid: int) -> list:
    """(key, message type, tc1 for TIMESYNC) of every frame the autopilot sent a ground station, in the .tlog's order
    (not its frames to the sim, not the log component's .tlog-only frames)."""
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    out = []
    while (m := log.recv_msg()) is not None:
        t = m.get_type()
        if m.get_srcSystem() == sysid and m.get_srcComponent() == 1 and t not in ("HIL_ACTUATOR_CONTROLS", "BAD_DATA"):
            out.append((key(m.get_msgbuf()), t, getattr(m, "tc1", None)))
    return out


class Received:
    """What one client received: frame keys and the link's sequence numbers, in order."""

    def __init__(self) -> None:
        self.keys: list[bytes] = []
        self.seqs: list[int] = []
        self.error: BaseException | None = None

    def add(self, msg) -> None:
        buf = msg.get_msgbuf()
        self.keys.append(key(buf))
        self.seqs.append(buf[4])

    def gaps(self) -> int:
        return sum(1 for a, b in zip(self.seqs, self.seqs[1:]) if (a + 1) & 0xFF != b)


def connect_tcp(port: int, wall_s: float = 20.0) -> socket.socket:
    end = time.monotonic() + wall_s
    while True:
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, TCP_CHUNK_BYTES)
        try:
            s.connect(("127.0.0.1", port))
            return s
        except ConnectionRefusedError:
            s.close()
            if time.monotonic() > end:
                raise
            time.sleep(0.1)  # pacing the connect retries while the autopilot starts


def read_tcp(sock: socket.socket, got: Received) -> None:
    """Until the vehicle closes the connection, a few KiB at a time."""
    parser = mavlink.MAVLink(None)
    sock.settimeout(30.0)
    try:
        while data := sock.recv(TCP_CHUNK_BYTES):
            for m in parser.parse_buffer(data) or []:
                got.add(m)
            time.sleep(TCP_READ_PAUSE_S)  # a busy ground station (load, not synchronisation)
    except BaseException as exc:  # reported by the test
        got.error = exc


def read_udp(sock: socket.socket, got: Received, stop: threading.Event) -> None:
    """Until ``stop`` and an empty socket; answering the vehicle's TIMESYNC requests, stopping now and then."""
    parser = mavlink.MAVLink(None)
    me = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sock.settimeout(0.2)
    n = 0
    try:
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except TimeoutError:
                if stop.is_set():
                    return
                continue
            for m in parser.parse_buffer(data) or []:
                got.add(m)
                if m.get_type() == "TIMESYNC" and m.tc1 == 0:
                    sock.sendto(me.timesync_encode(time.monotonic_ns(), m.ts1).pack(me), addr)
            n += 1
            if n % UDP_BURST == 0:
                time.sleep(UDP_BUSY_S)  # a busy ground station (load, not synchronisation)
    except BaseException as exc:
        got.error = exc


def free_udp_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))  # Linux's default receive buffer: the window must fit it
    return s


def test_tcp_and_opted_in_udp_clients_receive_every_message_in_order(tmp_path):
    udp = free_udp_socket()
    instance, lock = claim_instance()
    v = None
    udp_got, tcp_got, stop = Received(), Received(), threading.Event()
    udp_reader = threading.Thread(target=read_udp, args=(udp, udp_got, stop), daemon=True)
    udp_reader.start()
    try:
        from autopilot.wire.instance import ports

        tcp_port = ports(instance)["tcp"]
        v = SitlVehicle(
            instance, lock, tmp_path, connect=False,
            sim_args=["--duration", f"{FLIGHT_S:g}"],
            autopilot_args=["--script", SCRIPT, "--no-default-gcs", "--gcs", f"tcpin:127.0.0.1:{tcp_port}",
                            "--gcs-sync", f"udpout:127.0.0.1:{udp.getsockname()[1]}"],
        )  # fmt: skip
        tcp = connect_tcp(tcp_port)
        tcp_reader = threading.Thread(target=read_tcp, args=(tcp, tcp_got), daemon=True)
        tcp_reader.start()
        v.proc.procs["sim"].wait(60.0 + FLIGHT_S)  # the sim ends the flight at FLIGHT_S of sim time
        v.stop_autopilot(kill=False)  # it gives the TCP client what it still has queued, then closes
        tcp_reader.join(30.0)
        stop.set()
        udp_reader.join(30.0)
        tcp.close()
        log = v.proc.logs["autopilot"].read_text()
        sent = sent_to_ground_stations(v.tlogs()[-1], v.sysid)
    finally:
        udp.close()
        if v is not None:
            v.close()
    assert tcp_got.error is None and udp_got.error is None, (tcp_got.error, udp_got.error)
    assert not tcp_reader.is_alive() and not udp_reader.is_alive()
    # Both links share the default stream table, so both got the same telemetry; the TIMESYNC requests went to the
    # UDP client alone. Each client got, from its first frame on, exactly what the .tlog shows, in order.
    for name, got, expected in (
        ("tcp", tcp_got, [k for k, t, tc1 in sent if not (t == "TIMESYNC" and tc1 == 0)]),
        ("udp", udp_got, [k for k, _t, _tc1 in sent]),
    ):
        assert len(got.keys) > 40 * FLIGHT_S, (name, len(got.keys))
        tail = aligned(expected, got.keys)
        assert got.keys == tail, (name, len(got.keys), len(tail), first_difference(got.keys, tail))
        assert got.gaps() == 0, name
        print(f"{name}: {len(got.keys)} messages received of {len(tail)} sent since its first, none lost")
    # Nothing dropped, the clock did wait for them, and nobody stalled.
    assert re.search(r"link tcp:\S+ \d+ frames written, 0 dropped", log), log[-2000:]
    assert not re.search(r"[1-9]\d* dropped", log), log[-2000:]
    held = re.search(r"clock held for ground stations: (\d+) ticks, ([\d.]+) s of wall time, (\d+) stalls", log)
    assert held and int(held[1]) > 0 and int(held[3]) == 0, log[-2000:]
    print(held[0])


def aligned(expected: list, got: list) -> list:
    """The part of ``expected`` from the client's first frame on (a heartbeat may repeat: the start that fits)."""
    starts = [i for i, k in enumerate(expected) if k == got[0]]
    return next((expected[i:] for i in starts if expected[i:] == got), expected[starts[-1] :] if starts else [])


def first_difference(a: list, b: list) -> int | None:
    return next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), None)


def watch_udp(sock: socket.socket, arrivals: list, stop: threading.Event) -> None:
    """The wall time of every datagram on ``sock`` until ``stop``: nothing parsed, so it keeps up with the vehicle."""
    sock.settimeout(0.1)
    while not stop.is_set():
        try:
            sock.recv(65535)
        except TimeoutError:
            continue
        arrivals.append(time.monotonic())


def heartbeats(sock: socket.socket, me, stop: threading.Event) -> None:
    """A ground station's HEARTBEAT every half second on ``sock`` until ``stop``."""
    while not stop.wait(0.5):
        sock.send(me.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(me))


def test_a_client_that_stops_reading_holds_the_clock_only_until_its_timeout(sitl_factory):
    """A second TCP client asks for every stream at 50 Hz, then stops reading (it still sends its HEARTBEATs): the
    vehicle stops, for the timeout (a bare UDP listener on the vehicle's ground-station port hears nothing meanwhile),
    and goes on; the fixture's client hears why (STATUSTEXT), the log has the line; once the second client reads again
    the vehicle says it holds the clock again."""
    timeout_s = 2.0
    v = sitl_factory(autopilot_args=["--gcs-sync-timeout", f"{timeout_s:g}"])
    c = v.client
    c.wait_ready()
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", v.proc.ports["qgc"]))
    arrivals: list[float] = []
    stop = threading.Event()
    watcher = threading.Thread(target=watch_udp, args=(listener, arrivals, stop), daemon=True)
    watcher.start()
    try:
        stalled = connect_tcp(v.proc.ports["tcp"])
        me = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
        stalled.sendall(me.request_data_stream_encode(v.sysid, 1, mavlink.MAV_DATA_STREAM_ALL, 50, 1).pack(me))
        beats = threading.Thread(target=heartbeats, args=(stalled, me, stop), daemon=True)
        beats.start()  # alive, only not reading: a ground station whose reader is stuck
        c.wait(lambda s: any("stalled: clock not held" in t for t in s.texts), vehicle_s=1e9, what="stall", wall_s=60)
        c.wait(lambda s: True, vehicle_s=1.0, what="a message after the stall")  # caught up: the freeze is over
    finally:
        stop.set()
        watcher.join(5.0)
        listener.close()
    beats.join(5.0)
    frozen_s = max(b - a for a, b in zip(arrivals, arrivals[1:]))
    assert 0.8 * timeout_s <= frozen_s <= timeout_s + 3.0, frozen_s
    name = next(t for t in c.state.texts if "stalled: clock not held" in t).split()[1]
    assert name.startswith("tcp:127.0.0.1:") and name != f"tcp:127.0.0.1:{c.conn.port.getsockname()[1]}"
    # It reads again: the vehicle holds the clock for it again, and says so.
    stalled.setblocking(False)
    n = len(c.state.texts)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and not any("reading: clock held" in t for t in c.state.texts[n:]):
        try:
            while stalled.recv(1 << 16):
                pass
        except BlockingIOError:
            pass
        c.recv(timeout_s=0.1)
    assert f"GCS {name} reading: clock held" in c.state.texts[n:]
    stalled.close()
    log = v.proc.logs["autopilot"].read_text()
    assert f"GCS {name} took nothing for {timeout_s:g} s of wall time" in log and f"GCS {name} reads again" in log


def fly_scripted(tmp_path, name: str, autopilot_args: list[str], flight_s: float) -> tuple[bytes, str]:
    """A seeded scripted flight of ``flight_s`` to its end: (the sim's truth CSV, the autopilot's log)."""
    instance, lock = claim_instance()
    v = SitlVehicle(instance, lock, tmp_path / name, connect=False, sim_args=["--duration", f"{flight_s:g}"],
                    autopilot_args=["--script", SCRIPT, "--no-default-gcs", *autopilot_args])  # fmt: skip
    try:
        v.proc.procs["sim"].wait(60.0 + flight_s)  # it closes its truth file as it ends
        v.stop_autopilot(kill=False)
        return v.truth_csv.read_bytes(), v.proc.logs["autopilot"].read_text()
    finally:
        v.close()


def test_a_slow_client_changes_wall_time_only(tmp_path):
    """The same seeded flight with nobody listening and with an opted-in client that keeps the clock waiting: the
    sim's truth is the same to the last bit."""
    alone, _log = fly_scripted(tmp_path, "alone", [], 30.0)
    udp, got, stop = free_udp_socket(), Received(), threading.Event()
    reader = threading.Thread(target=read_udp, args=(udp, got, stop), daemon=True)
    reader.start()
    try:
        waited, log = fly_scripted(tmp_path, "waited", ["--gcs-sync", f"udpout:127.0.0.1:{udp.getsockname()[1]}"], 30.0)
    finally:
        stop.set()
        reader.join(10.0)
        udp.close()
    held = re.search(r"clock held for ground stations: (\d+) ticks", log)
    assert held and int(held[1]) > 0, log[-2000:]  # the client did keep the clock waiting
    assert len(alone) > 1000 and waited == alone
