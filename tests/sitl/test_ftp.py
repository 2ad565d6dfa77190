"""MAVLink FTP against a real lockstep vehicle over UDP: the unit fuzz sequence (its first 2000 payloads), each
request answered; then ``@PARAM/param.pck`` downloaded as QGroundControl does and equal to the parameter list,
PARAM_REQUEST_LIST still served and a takeoff flown."""

import struct
import time

import pytest

from ..unit.ftp_fuzz import ACK, BURST, NAK, OPEN_RO, PARAM_PATH, RESET, fields, fuzz_payloads, payload, read_param_pck

pytestmark = pytest.mark.sitl

SPEED = 4.0  # lockstep paced: the client keeps up with the telemetry while it waits for each answer
N_FUZZ = 2000
ANSWER_WALL_S = 2.0


def ftp_request(c, body: bytes, wall_s: float = ANSWER_WALL_S) -> list[dict]:
    """Send one request; the replies to it (seq + 1 onwards, same req_opcode) until its last: a NAK, a plain ACK,
    or a burst's burst_complete. Empty if none came within ``wall_s``."""
    seq, _session, opcode = struct.unpack_from("<HBB", body)
    c.conn.mav.file_transfer_protocol_send(0, c.sysid, 1, list(body))
    replies: list[dict] = []
    want = (seq + 1) & 0xFFFF
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        msg = c.recv(("FILE_TRANSFER_PROTOCOL",), timeout_s=end - time.monotonic())
        if msg is None:
            break
        reply = fields(msg.payload)
        if reply["seq"] != want or reply["req_opcode"] != opcode:
            continue  # a stale reply (the rest of an earlier burst)
        replies.append(reply)
        want = (want + 1) & 0xFFFF
        if not (opcode == BURST and reply["opcode"] == ACK and not reply["burst_complete"]):
            break
    return replies


def download(c, session: int, seq: int) -> bytes:
    [opened] = ftp_request(c, payload(seq, session, OPEN_RO, PARAM_PATH))
    assert opened["opcode"] == ACK, opened
    (length,) = struct.unpack("<I", opened["data"])
    data = bytearray()
    seq += 2
    while True:
        replies = ftp_request(c, payload(seq, session, BURST, offset=len(data), size=239))
        assert replies, "burst unanswered"
        if replies[0]["opcode"] == NAK:
            assert replies[0]["data"][0] == 6  # EOF
            break
        for r in replies:
            assert r["offset"] == len(data)
            data += r["data"]
        seq = replies[-1]["seq"] + 1
    assert len(data) == length
    return bytes(data)


def test_ftp_fuzz_over_udp_then_param_download_params_and_takeoff(sitl_factory):
    v = sitl_factory(speed=SPEED)
    c = v.client
    c.wait_ready()
    answered = expected = 0
    t0 = time.monotonic()
    for body in fuzz_payloads(N_FUZZ, seed=12):
        opcode = body[3]
        if opcode in (ACK, NAK):
            c.conn.mav.file_transfer_protocol_send(0, c.sysid, 1, list(body))  # never answered
            continue
        expected += 1
        answered += bool(ftp_request(c, body))
    fuzz_wall_s = time.monotonic() - t0
    assert v.proc.dead() == []
    assert answered == expected, f"{expected - answered} of {expected} requests unanswered"

    # A QGroundControl-style download after the abuse, once this client has closed what the fuzz left open.
    [reset] = ftp_request(c, payload(39990, 0, RESET))
    assert reset["opcode"] == ACK
    magic, num, total, entries = read_param_pck(download(c, session=200, seq=40000))
    listed = c.param_list()
    assert (magic, num, total) == (0x671B, len(listed), len(listed))
    assert {name: value for name, value, _ in entries} == listed

    c.arm()
    c.takeoff(5.0)
    held = c.wait_altitude(5.0, 0.3, 2.0, vehicle_s=40.0)
    assert abs(held.alt_m - 5.0) <= 0.3
    c.land()
    c.wait_landed(vehicle_s=60.0)
    print(f"\nFTP fuzz over UDP: {expected} requests answered in {fuzz_wall_s:.1f} s wall; param.pck {num} params")
