"""The sim link's shared-memory mailboxes (autopilot/wire/shm.py), both ends in one process: a spinning pair's
frames and replies go through them, a knock and a doorbell still go by UDP, a newer autopilot takes them over, and
bytes that never crossed a wire parse as the checked ones do."""

from __future__ import annotations

import os
import socket

import pytest

from autopilot.shell.simlink import SimLink
from autopilot.wire import shm
from autopilot.wire.dialect import MAV
from autopilot.wire.framing import split_v2
from autopilot.wire.simlink import SENSOR_MSGS, SimCodec
from sim_bridge.sim.cli import build_parser
from sim_bridge.sim.config import SimConfig
from sim_bridge.sim.link import AutopilotEnd
from sim_bridge.sim.process import Sim


@pytest.fixture
def sim_end():
    end = AutopilotEnd.bind("127.0.0.1", 0, mailboxes=True)
    yield end
    end.close()


def knock(end: AutopilotEnd, ap: SimLink) -> None:
    """The autopilot's HEARTBEAT (which attaches it first), taken by the sim as its new peer."""
    ap.send_heartbeat()
    end.sock.setblocking(True)
    _data, addr = end.sock.recvfrom(65535)
    end.sock.setblocking(False)
    end.set_peer(addr)


def frames_of(n: int) -> list[bytes]:
    sim = Sim(SimConfig.from_args(build_parser().parse_args(["--port", "0", "--seed", "3"])))
    try:
        out = []
        for _ in range(n):
            out.append(sim.frame())
            sim._advance(0.55)
        return out
    finally:
        sim.close()


def test_a_spinning_pair_meets_in_the_mailboxes(sim_end):
    port = sim_end.sock.getsockname()[1]
    assert sim_end.box is not None and os.path.exists(shm.path_for(port))
    ap = SimLink("127.0.0.1", port, sysid=1, period_us=10000, mailboxes=True)
    try:
        knock(sim_end, ap)
        assert sim_end.on_box and sim_end.box.ap_port() == ap.sock.getsockname()[1]
        frame = frames_of(1)[0]
        sim_end.send(frame)
        assert ap.frame_waiting() and sim_end.box_frames == 1
        (f,) = ap.read_frames(1)
        assert ap.via_box and not ap.frame_waiting() and ap.read_frames(1) == []  # taken once
        assert b"".join(bytes(m.get_msgbuf()) for m in f.raw) == frame  # the same bytes as the datagram
        ap.send_failure(MAV.FAILURE_UNIT_SENSOR_GPS, MAV.FAILURE_TYPE_OFF)  # goes ahead of the next reply
        assert sim_end.take_reply() is None
        reply = ap.send_actuator(f.time_us, 0.5, True)
        data = sim_end.take_reply()
        assert data is not None and data.endswith(reply) and sim_end.take_reply() is None
        kinds = SimCodec(sysid=1).parse(data, False)
        assert [k for k, _t, _u in kinds] == ["failure", "actuator"]
        assert kinds[0][1:] == (MAV.FAILURE_UNIT_SENSOR_GPS, MAV.FAILURE_TYPE_OFF)
        ap.sock.setblocking(True)
        ap.sock.settimeout(0.2)
        with pytest.raises(socket.timeout):  # nothing of it went by UDP
            ap.sock.recv(65535)
    finally:
        ap.close()


def test_a_sleeping_side_is_rung(sim_end):
    port = sim_end.sock.getsockname()[1]
    ap = SimLink("127.0.0.1", port, sysid=1, period_us=10000, mailboxes=True)
    try:
        knock(sim_end, ap)
        assert ap.box is not None
        ap.box.ap_sleeping(True)
        sim_end.send(frames_of(1)[0])
        ap.sock.setblocking(True)
        assert ap.sock.recv(65535, socket.MSG_PEEK) == shm.DOORBELL
        ap.sock.setblocking(False)
        ap.box.ap_sleeping(False)
        (f,) = ap.read_frames(1)  # the frame from the mailbox; the doorbell is left, and read past
        assert ap.read_frames(1) == [] and ap.via_box
        sim_end.box.sim_sleeping(True)
        ap.send_actuator(f.time_us, 0.5, True)
        sim_end.sock.setblocking(True)
        assert sim_end.sock.recv(65535) == shm.DOORBELL and sim_end.take_reply() is not None
    finally:
        ap.close()


def test_a_newer_autopilot_takes_the_mailboxes_over(sim_end):
    port = sim_end.sock.getsockname()[1]
    old = SimLink("127.0.0.1", port, sysid=1, period_us=10000, mailboxes=True)
    new = SimLink("127.0.0.1", port, sysid=1, period_us=10000, mailboxes=True)
    try:
        knock(sim_end, old)
        knock(sim_end, new)
        assert sim_end.box.ap_port() == new.sock.getsockname()[1] and sim_end.on_box
        sim_end.send(frames_of(1)[0])
        assert old.read_frames(1) == [] and old.box is None  # it lets go
        assert len(new.read_frames(1)) == 1 and new.via_box
    finally:
        old.close()
        new.close()


def test_udp_only_when_either_side_does_not_spin_or_says_off(sim_end, monkeypatch):
    port = sim_end.sock.getsockname()[1]
    plain = SimLink("127.0.0.1", port, sysid=1, period_us=10000)  # not spinning: never attaches
    try:
        knock(sim_end, plain)
        assert plain.box is None and not sim_end.on_box
    finally:
        plain.close()
    monkeypatch.setenv(shm.ENV, "off")
    assert not shm.enabled()
    end = AutopilotEnd.bind("127.0.0.1", 0, mailboxes=True)
    try:
        assert end.box is None
    finally:
        end.close()


def test_the_file_is_the_sims_own():
    a = shm.Mailboxes.create(65001)
    assert a is not None
    try:
        assert shm.Mailboxes.attach(65002, 1) is None  # no sim on that port
        b = shm.Mailboxes.create(65001)  # a new sim on the port (the last one died) makes a new file
        assert b is not None and not a.current() and b.current()
        a.close(unlink=True)  # not its file any more: left alone
        assert os.path.exists(shm.path_for(65001))
        b.close(unlink=True)
        assert not os.path.exists(shm.path_for(65001))
    finally:
        if os.path.exists(shm.path_for(65001)):
            os.unlink(shm.path_for(65001))


def test_a_frame_too_big_for_its_mailbox_goes_by_udp(sim_end):
    assert sim_end.box is not None and not sim_end.box.post_frame(bytes(shm.BOX + 1))
    assert sim_end.box.post_frame(bytes(shm.BOX))


def test_trusted_bytes_parse_as_checked_ones():
    frames = frames_of(400)  # GPS, battery and rangefinder reports among them
    ids = {len(split_v2(f, SENSOR_MSGS)) for f in frames}
    assert ids >= {3, 4}, ids
    for f in frames:
        assert split_v2(f, SENSOR_MSGS, False) == split_v2(f, SENSOR_MSGS)
    signed = bytearray(frames[0])
    signed[2] = 1  # incompat_flags: signed
    assert split_v2(bytes(signed), SENSOR_MSGS, False) is None
    assert split_v2(frames[0][:-1], SENSOR_MSGS, False) is None
