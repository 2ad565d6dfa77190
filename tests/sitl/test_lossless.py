"""Issue 23, lossless lockstep: in lockstep at full speed a client of the vehicle's TCP port and an opted-in UDP client
(``--gcs-sync``) receive every message the vehicle's .tlog shows was sent to them, in order, however slowly they
read; a client that stops reading holds the clock only until its timeout, and the vehicle says so.

The clients here are plain sockets and pymavlink's parser, so nothing of the project's client is assumed: the TCP one
has a small receive buffer, the UDP one Linux's default (208 KiB) and answers the vehicle's TIMESYNC requests as
MAVLink asks. Every ``PAUSE_EVERY_S`` of the vehicle time they have read (the UDP one in the flight's first sixth,
the TCP one after it, so each is seen holding the clock alone), a client stops reading until the vehicle's clock
stands still (its buffers full, the vehicle waits for it), as a third client, a plain UDP ground station that does
not hold the clock, hears it; so the hold is exercised however fast the machine is. ``VTOL_LOSSLESS_FLIGHT_S``
sets the flight's length (vehicle s; 600 for the issue's 10 minutes).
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
TCP_CHUNK_BYTES = 4096  # the slow TCP client's receive buffer and read size
PAUSE_EVERY_S = 4.0  # vehicle: a slow client stops reading after this much of the vehicle's time...
STILL_S = 0.5  # wall: ...until the vehicle's time has stood still this long (well within --gcs-sync-timeout)
HELD_WALL_S = 120.0  # wall: a pause waits at most this long for the clock to stand still (a loaded machine)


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


def free_udp_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))  # Linux's default receive buffer: the window must fit it
    return s


class VehicleClock:
    """The vehicle's time (``time_boot_ms``) as a plain UDP ground station hears it: one that does not hold the clock,
    so it tells when the clock stands still. ``url`` is the ``--gcs`` endpoint that feeds it."""

    def __init__(self) -> None:
        self.sock = free_udp_socket()
        self.url = f"udpout:127.0.0.1:{self.sock.getsockname()[1]}"
        self.ms = -1
        self.moved_wall = time.monotonic()
        self.claimed_ms = -1  # the vehicle time of the last stand-still a caller had
        self.changed = threading.Condition()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        parser = mavlink.MAVLink(None)
        self.sock.settimeout(0.1)
        while not self.stop.is_set():
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            for m in parser.parse_buffer(data) or []:
                ms = getattr(m, "time_boot_ms", None)
                if ms is not None and ms > self.ms:
                    with self.changed:
                        self.ms, self.moved_wall = ms, time.monotonic()
                        self.changed.notify_all()

    def wait_still(self) -> int | None:
        """For at least ``STILL_S`` of wall time, until the vehicle's time has not moved for ``STILL_S``, at most
        ``HELD_WALL_S``: the vehicle's time then, if this is a stand-still no caller has had (one that goes on from
        an earlier call, or held for another client, is not this caller's), else None."""
        start = time.monotonic()
        end = start + HELD_WALL_S
        with self.changed:
            while True:
                now = time.monotonic()
                still_s = now - max(self.moved_wall, start)
                if self.ms >= 0 and still_s >= STILL_S:
                    new = self.ms > self.claimed_ms
                    self.claimed_ms = self.ms
                    return self.ms if new else None
                if now >= end:
                    return None
                self.changed.wait(min(end - now, STILL_S - still_s))

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5.0)
        self.sock.close()


class Received:
    """What one client received: frame keys and the link's sequence numbers, in order. Every ``PAUSE_EVERY_S`` of
    the vehicle time it has read, from ``pause_from_s`` on, until ``pause_until_s``, it stops reading until ``clock``
    stands still; ``ahead_s`` lists how far the vehicle had run ahead of it each time it stood still for it (a new
    stand-still, before the flight's end at ``flight_s``, when it stands still for good)."""

    def __init__(self, clock: VehicleClock, flight_s: float, pause_from_s: float, pause_until_s: float) -> None:
        self.keys: list[bytes] = []
        self.seqs: list[int] = []
        self.error: BaseException | None = None
        self.clock = clock
        self.pause_ms = 1000.0 * pause_from_s
        self.until_ms = 1000.0 * pause_until_s
        self.end_ms = 1000.0 * (flight_s - 0.5)
        self.ahead_s: list[float] = []

    def add(self, msg) -> None:
        buf = msg.get_msgbuf()
        self.keys.append(key(buf))
        self.seqs.append(buf[4])
        ms = getattr(msg, "time_boot_ms", None)
        if ms is not None and self.pause_ms <= ms < self.until_ms:
            still_ms = self.clock.wait_still()  # a busy ground station: the vehicle must wait for it
            if still_ms is not None and still_ms < self.end_ms:
                self.ahead_s.append((still_ms - ms) / 1000.0)
            self.pause_ms = ms + PAUSE_EVERY_S * 1000.0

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
    except BaseException as exc:  # reported by the test
        got.error = exc


def read_udp(sock: socket.socket, got: Received, stop: threading.Event) -> None:
    """Until ``stop`` and an empty socket; answering the vehicle's TIMESYNC requests."""
    parser = mavlink.MAVLink(None)
    me = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sock.settimeout(0.2)
    try:
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except TimeoutError:
                if stop.is_set():
                    return
                continue
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "TIMESYNC" and m.tc1 == 0:
                    sock.sendto(me.timesync_encode(time.monotonic_ns(), m.ts1).pack(me), addr)
                got.add(m)
    except BaseException as exc:
        got.error = exc


def test_tcp_and_opted_in_udp_clients_receive_every_message_in_order(tmp_path):
    udp, clock = free_udp_socket(), VehicleClock()
    instance, lock = claim_instance()
    v = None
    # Each stops reading in its part of the flight alone, so what stands the clock still is that client: UDP early
    # (its window fills in a vehicle second or two), TCP after (its buffers hold a few seconds of telemetry).
    split_s = FLIGHT_S / 6
    udp_got, tcp_got = Received(clock, FLIGHT_S, PAUSE_EVERY_S, split_s), Received(clock, FLIGHT_S, split_s, FLIGHT_S)
    stop = threading.Event()
    udp_reader = threading.Thread(target=read_udp, args=(udp, udp_got, stop), daemon=True)
    udp_reader.start()
    try:
        from autopilot.wire.instance import ports

        tcp_port = ports(instance)["tcp"]
        v = SitlVehicle(
            instance, lock, tmp_path, connect=False,
            sim_args=["--duration", f"{FLIGHT_S:g}"],
            autopilot_args=["--script", SCRIPT, "--no-default-gcs", "--gcs", f"tcpin:127.0.0.1:{tcp_port}",
                            "--gcs", clock.url, "--gcs-sync", f"udpout:127.0.0.1:{udp.getsockname()[1]}"],
        )  # fmt: skip
        tcp = connect_tcp(tcp_port)
        tcp_reader = threading.Thread(target=read_tcp, args=(tcp, tcp_got), daemon=True)
        tcp_reader.start()
        v.proc.procs["sim"].wait(60.0 + 2.0 * FLIGHT_S)  # the sim ends the flight at FLIGHT_S of sim time
        v.stop_autopilot(kill=False)  # it gives the TCP client what it still has queued, then closes
        tcp_reader.join(30.0)
        stop.set()
        udp_reader.join(30.0)
        tcp.close()
        log = v.proc.logs["autopilot"].read_text()
        sent = sent_to_ground_stations(v.tlogs()[-1], v.sysid)
    finally:
        udp.close()
        clock.close()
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
        # It stopped reading until the clock stood still, more than once: the vehicle waited for it.
        assert len(got.ahead_s) >= 2, (name, got.ahead_s)
        print(
            f"{name}: {len(got.keys)} messages received of {len(tail)} sent since its first, none lost; "
            f"held {len(got.ahead_s)} times, the vehicle ahead of it by {max(got.ahead_s):.1f} s at most"
        )
    # Nothing dropped, the clock did wait for them, and nobody stalled.
    assert re.search(r"link tcp:\S+ \d+ writes, 0 dropped", log), log[-2000:]
    assert not re.search(r"[1-9]\d* dropped", log), log[-2000:]
    held = re.search(r"clock held for ground stations: (\d+) ticks, ([\d.]+) s of wall time, (\d+) stalls", log)
    # Every stand-still a client saw was a tick the vehicle held, as long as that client's pause at least.
    stills = len(tcp_got.ahead_s) + len(udp_got.ahead_s)
    assert held and int(held[1]) >= stills and float(held[2]) >= STILL_S * stills and int(held[3]) == 0, log[-2000:]
    print(held[0])


def aligned(expected: list, got: list) -> list:
    """The part of ``expected`` from the client's first frame on (a heartbeat may repeat: the start that fits)."""
    starts = [i for i, k in enumerate(expected) if k == got[0]]
    return next((expected[i:] for i in starts if expected[i:] == got), expected[starts[-1] :] if starts else [])


def first_difference(a: list, b: list) -> int | None:
    return next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), None)


def watch_udp(sock: socket.socket, arrivals: list, stop: threading.Event, heard: threading.Condition) -> None:
    """The wall time of every datagram on ``sock`` until ``stop``, each one notified on ``heard``: nothing parsed, so
    it keeps up with the vehicle."""
    sock.settimeout(0.1)
    while not stop.is_set():
        try:
            sock.recv(65535)
        except TimeoutError:
            continue
        with heard:
            arrivals.append(time.monotonic())
            heard.notify_all()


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
    stop, heard = threading.Event(), threading.Condition()
    watcher = threading.Thread(target=watch_udp, args=(listener, arrivals, stop, heard), daemon=True)
    watcher.start()
    try:
        with heard:  # the port is heard before the freeze (a refused port rests a moment: autopilot.shell.links)
            assert heard.wait_for(lambda: arrivals, 30.0), "nothing on the ground-station port"
        stalled = connect_tcp(v.proc.ports["tcp"])
        me = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
        stalled.sendall(me.request_data_stream_encode(v.sysid, 1, mavlink.MAV_DATA_STREAM_ALL, 50, 1).pack(me))
        beats = threading.Thread(target=heartbeats, args=(stalled, me, stop), daemon=True)
        beats.start()  # alive, only not reading: a ground station whose reader is stuck
        c.wait(lambda s: any("stalled: clock not held" in t for t in s.texts), vehicle_s=1e9, what="stall", wall_s=60)
        said = time.monotonic()  # the vehicle says so as the freeze ends
        c.wait(lambda s: True, vehicle_s=1.0, what="a message after the stall")  # caught up: the freeze is over
        with heard:  # and the port is heard after it (the watcher may not have run yet on a loaded machine)
            assert heard.wait_for(lambda: arrivals[-1] > said, 30.0), "nothing on the ground-station port after"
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
    flight_s = 30.0
    alone, _log = fly_scripted(tmp_path, "alone", [], flight_s)
    udp, clock, stop = free_udp_socket(), VehicleClock(), threading.Event()
    got = Received(clock, flight_s, PAUSE_EVERY_S, flight_s)
    reader = threading.Thread(target=read_udp, args=(udp, got, stop), daemon=True)
    reader.start()
    try:
        sync = f"udpout:127.0.0.1:{udp.getsockname()[1]}"
        waited, log = fly_scripted(tmp_path, "waited", ["--gcs", clock.url, "--gcs-sync", sync], flight_s)
    finally:
        stop.set()
        reader.join(10.0)
        udp.close()
        clock.close()
    held = re.search(r"clock held for ground stations: (\d+) ticks, ([\d.]+) s of wall time, (\d+) stalls", log)
    # The client did keep the clock waiting, each time it saw it stand still.
    stills = len(got.ahead_s)
    assert held and stills >= 2 and int(held[1]) >= stills and float(held[2]) >= STILL_S * stills, (stills, log[-2000:])
    assert int(held[3]) == 0, held[0]
    assert len(alone) > 1000 and waited == alone


def test_a_slow_client_is_never_more_than_a_window_behind(sitl_factory):
    """The plugin's client speaks TIMESYNC, so the vehicle holds it to a window of bytes (``TCP_WINDOW_BYTES``), not
    to what the sockets' buffers hold (tens of vehicle seconds of telemetry on loopback). A client that reads slower
    than the vehicle runs (a loaded machine: here a millisecond per message) is kept close behind; so when its wait
    ends and the next one reads up to "now", it skips a fraction of a vehicle second, and a state that lasted a few
    seconds (a failsafe's LAND, which a suite run missed that way) is seen."""
    v = sitl_factory()
    c = v.client
    c.wait_ready()
    skipped = []
    for _ in range(3):
        c.listeners.append(lambda _m: time.sleep(0.001))  # a slow reader: the load, not a synchronisation
        end = c.vehicle_time() + 10.0
        c.wait(lambda s, end=end: s.time_s >= end, vehicle_s=20.0, what="10 s read slowly", caught_up=True)
        c.listeners.pop()
        read_to = c.state.time_s
        c.catch_up()  # as the next wait does: on to the vehicle's "now"
        skipped.append(round(c.state.time_s - read_to, 2))
    print(f"a slow client's next wait skipped {max(skipped):.2f} s of vehicle time at most: {skipped}")
    assert max(skipped) < 2.0, skipped
    assert not any("stalled" in t for t in c.state.texts)
