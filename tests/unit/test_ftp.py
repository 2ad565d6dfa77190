"""MAVLink FTP, read-only, over the shell rig (in memory): every request packed by a ground station's codec, routed
by the inbound router to FtpService, and the answers parsed back. Spec: https://mavlink.io/en/services/ftp.html.

The parameter file is checked with the independent reader of ``ftp_fuzz`` (written from the format description),
never with the packer.
"""

import struct
import time
from collections import Counter

import pytest

from autopilot.core.params import PARAMS, SPECS
from autopilot.shell.ftp import BURST_MAX_REPLIES, MAX_SESSIONS, SESSION_EXPIRE_S, SESSION_REUSE_S
from autopilot.wire.dialect import codec

from .ftp_fuzz import (
    ACK,
    BURST,
    CRC32,
    LIST,
    NAK,
    OPEN_RO,
    PARAM_PATH,
    READ,
    RESET,
    TERMINATE,
    as_f32,
    fields,
    fuzz_payloads,
    payload,
    read_param_pck,
)
from .shell_rig import COMPID, GCS_COMP, GCS_SYS, SYSID, Rig, of_type

pytestmark = pytest.mark.unit

FAIL, INVALID_DATA_SIZE, INVALID_SESSION, NO_SESSIONS, EOF = 1, 3, 4, 5, 6
UNKNOWN_COMMAND, FILE_PROTECTED, FILE_NOT_FOUND = 7, 9, 10


def ftp(rig, body, link=None, mav=None, target=(SYSID, COMPID)) -> list[dict]:
    """One request; the FTP replies on its link, decoded (and nothing else was sent there)."""
    mav = mav or rig.gcs_mav
    got = rig.send(mav.file_transfer_protocol_encode(0, *target, body), link, mav)
    replies = of_type(got, "FILE_TRANSFER_PROTOCOL")
    assert len(replies) == len(got), [m.get_type() for m in got]
    sender = (0, mav.srcSystem, mav.srcComponent)
    assert all((m.target_network, m.target_system, m.target_component) == sender for m in replies)
    return [fields(m.payload) for m in replies]


def one(rig, body, **kw) -> dict:
    replies = ftp(rig, body, **kw)
    assert len(replies) == 1, replies
    return replies[0]


def nak_code(reply: dict) -> int:
    assert reply["opcode"] == NAK and reply["size"] == 1, reply
    return reply["data"][0]


def open_file(rig, session=0, seq=1, path=PARAM_PATH, **kw) -> int:
    reply = one(rig, payload(seq, session, OPEN_RO, path), **kw)
    assert (reply["opcode"], reply["size"], reply["session"], reply["req_opcode"]) == (ACK, 4, session, OPEN_RO)
    assert reply["seq"] == seq + 1
    return struct.unpack("<I", reply["data"])[0]


def burst_download(rig, session=0, seq=1, path=PARAM_PATH, size=239, **kw) -> bytes:
    """Open, then bursts until EOF, as QGroundControl does (next burst after each burst_complete)."""
    length = open_file(rig, session, seq, path, **kw)
    data = bytearray()
    seq += 2
    while True:
        replies = ftp(rig, payload(seq, session, BURST, offset=len(data), size=size), **kw)
        if replies[0]["opcode"] == NAK:
            assert nak_code(replies[0]) == EOF and len(replies) == 1
            break
        assert [r["seq"] for r in replies] == [(seq + 1 + k) & 0xFFFF for k in range(len(replies))]
        assert [r["burst_complete"] for r in replies] == [0] * (len(replies) - 1) + [1]
        for r in replies:
            assert (r["opcode"], r["req_opcode"], r["session"], r["offset"]) == (ACK, BURST, session, len(data))
            data += r["data"]
        seq = replies[-1]["seq"] + 1
    assert len(data) == length
    return bytes(data)


def table_entries(rig) -> list[tuple[str, float]]:
    return [(spec.name, as_f32(rig.params[spec.name])) for spec in PARAMS]


# -- the file ----------------------------------------------------------------------------------------------
def test_burst_download_parses_to_the_parameter_table():
    rig = Rig()
    data = burst_download(rig)
    magic, num, total, entries = read_param_pck(data)
    assert (magic, num, total) == (0x671B, len(PARAMS), len(PARAMS))
    assert [(name, value) for name, value, _ in entries] == table_entries(rig)
    assert all(default is None for _, _, default in entries)
    assert len(data) <= 4 * 239  # a whole download is a few burst replies (four for the table with sticks)
    print(f"\nparam.pck: {len(PARAMS)} parameters, {len(data)} bytes")


def test_read_file_in_chunks_gives_the_same_bytes_as_the_burst():
    rig = Rig()
    whole = burst_download(rig, session=1)
    length = open_file(rig, session=2, seq=100)
    got, seq = bytearray(), 102
    while True:
        reply = one(rig, payload(seq, 2, READ, offset=len(got), size=100))
        seq += 2
        if reply["opcode"] == NAK:
            assert nak_code(reply) == EOF
            break
        assert (reply["offset"], reply["req_opcode"]) == (len(got), READ)
        got += reply["data"]
    assert bytes(got) == whole and len(got) == length


def test_small_bursts_are_capped_and_continue():
    rig = Rig()
    assert burst_download(rig, size=10) == burst_download(rig, session=3, seq=900)
    open_file(rig, session=4, seq=50)
    replies = ftp(rig, payload(52, 4, BURST, size=10))
    assert len(replies) == BURST_MAX_REPLIES and replies[-1]["burst_complete"] == 1
    assert replies[-1]["size"] == 10  # a full last reply: the client asks for the next burst


def test_burst_size_zero_means_full_replies():
    rig = Rig()
    open_file(rig)
    replies = ftp(rig, payload(3, 0, BURST, size=0))
    assert replies[0]["size"] == 239 and replies[-1]["burst_complete"] == 1


def test_file_is_a_snapshot_taken_at_open():
    rig = Rig()
    open_file(rig, session=1)
    assert rig.params.set("ALT_KP", 0.75)[0]
    data = bytearray()
    for r in ftp(rig, payload(3, 1, BURST, size=239)):
        data += r["data"]
    assert dict((n, v) for n, v, _ in read_param_pck(bytes(data))[3])["ALT_KP"] == as_f32(0.5)
    fresh = dict((n, v) for n, v, _ in read_param_pck(burst_download(rig, session=2, seq=40))[3])
    assert fresh["ALT_KP"] == as_f32(0.75)


def test_with_defaults_carries_the_default_of_changed_parameters():
    rig = Rig()
    assert rig.params.set("ALT_KP", 0.6)[0] and rig.params.set("TKOFF_ALT", 12.0)[0]
    magic, num, total, entries = read_param_pck(burst_download(rig, path=PARAM_PATH + b"?withdefaults=1"))
    assert (magic, num, total) == (0x671C, len(PARAMS), len(PARAMS))
    assert [(n, v) for n, v, _ in entries] == table_entries(rig)
    defaults = {n: d for n, _, d in entries if d is not None}
    assert defaults == {"ALT_KP": as_f32(SPECS["ALT_KP"].default), "TKOFF_ALT": as_f32(SPECS["TKOFF_ALT"].default)}


def crc32_raw(data: bytes) -> int:
    """The reflected CRC-32 (polynomial 0xEDB88320) from a zero seed without final inversion, bit by bit."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


def test_crc32_of_the_file_as_ardupilot_computes_it():
    rig = Rig()
    data = burst_download(rig)
    reply = one(rig, payload(70, 0, CRC32, PARAM_PATH))
    assert reply["opcode"] == ACK and struct.unpack("<I", reply["data"])[0] == crc32_raw(data)
    assert nak_code(one(rig, payload(72, 0, CRC32, b"/nope"))) == FILE_NOT_FOUND


# -- directory ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("path", [b"/@PARAM/param.pck", b"@PARAM/param.pck\0", b"/@PARAM/param.pck?withdefaults=0"])
def test_other_spellings_of_the_file(path):
    """A leading slash (QGC's mftp:// URIs; ArduPilot ignores one), a counted NUL, withdefaults=0: the same file."""
    rig = Rig()
    assert burst_download(rig, path=path) == burst_download(rig, session=1, seq=50)


@pytest.mark.parametrize("path", [b"@PARAM", b"@PARAM/", b"/@PARAM"])
def test_list_param_directory(path):
    rig = Rig()
    length = len(burst_download(rig))
    reply = one(rig, payload(20, 0, LIST, path))
    assert (reply["opcode"], reply["req_opcode"]) == (ACK, LIST)
    assert reply["data"].split(b"\0")[:-1] == [f"Fparam.pck\t{length}".encode()]
    assert nak_code(one(rig, payload(22, 0, LIST, path, offset=1))) == EOF  # offset counts entries


def test_list_root_and_unknown_directory():
    rig = Rig()
    assert one(rig, payload(1, 0, LIST, b"/"))["data"] == b"D@PARAM\0"
    assert nak_code(one(rig, payload(3, 0, LIST, b"/APM/LOGS"))) == FILE_NOT_FOUND


# -- sessions ----------------------------------------------------------------------------------------------
def test_terminate_closes_the_session():
    rig = Rig()
    open_file(rig, session=5)
    reply = one(rig, payload(10, 5, TERMINATE))
    assert (reply["opcode"], reply["size"], reply["session"], reply["req_opcode"]) == (ACK, 0, 5, TERMINATE)
    assert nak_code(one(rig, payload(12, 5, READ, size=10))) == INVALID_SESSION
    assert nak_code(one(rig, payload(14, 5, TERMINATE))) == INVALID_SESSION
    assert rig.ftp.open_sessions == 0


def test_reset_closes_this_requesters_sessions_only():
    rig = Rig()
    open_file(rig, session=1)
    open_file(rig, session=2, seq=5)
    open_file(rig, session=1, seq=9, link=rig.b)  # another ground station on link b
    reply = one(rig, payload(20, 0, RESET))
    assert (reply["opcode"], reply["req_opcode"]) == (ACK, RESET)
    for session in (1, 2):
        assert nak_code(one(rig, payload(22 + session, session, BURST))) == INVALID_SESSION
    assert ftp(rig, payload(30, 1, BURST), link=rig.b)[0]["opcode"] == ACK


def test_sessions_are_bounded_and_idle_ones_reclaimed():
    rig = Rig()
    for session in range(MAX_SESSIONS):
        open_file(rig, session=session, seq=10 * session)
    assert nak_code(one(rig, payload(100, 9, OPEN_RO, PARAM_PATH))) == NO_SESSIONS
    assert nak_code(one(rig, payload(102, 3, OPEN_RO, PARAM_PATH))) == FAIL  # one file per session
    rig.wall_s += SESSION_REUSE_S - 0.1
    one(rig, payload(104, 1, READ, size=5))  # session 1 in use; session 0 the least recently used
    rig.wall_s += 0.2
    open_file(rig, session=9, seq=106)  # took over the idle session 0
    assert nak_code(one(rig, payload(108, 0, READ, size=5))) == INVALID_SESSION
    assert one(rig, payload(110, 1, READ, size=5))["opcode"] == ACK
    rig.wall_s += SESSION_EXPIRE_S
    assert nak_code(one(rig, payload(112, 1, READ, size=5))) == INVALID_SESSION
    assert rig.ftp.open_sessions == 0


def test_a_repeated_request_gets_the_same_reply():
    """ "Timeouts/Resending": the same seq again means the reply was lost; it is sent again, not re-run."""
    rig = Rig()
    first = one(rig, payload(40, 2, OPEN_RO, PARAM_PATH))
    assert one(rig, payload(40, 2, OPEN_RO, PARAM_PATH)) == first and first["opcode"] == ACK
    assert nak_code(one(rig, payload(42, 2, OPEN_RO, PARAM_PATH))) == FAIL  # a new request: already open
    ended = one(rig, payload(44, 2, TERMINATE))
    assert one(rig, payload(44, 2, TERMINATE)) == ended and ended["opcode"] == ACK


def test_seq_wraps():
    rig = Rig()
    assert one(rig, payload(0xFFFF, 0, OPEN_RO, PARAM_PATH))["seq"] == 0
    replies = ftp(rig, payload(0xFFFF, 0, BURST, size=239))
    assert [r["seq"] for r in replies][:2] == [0, 1]  # wraps from 0xFFFF to 0


# -- the NAK codes -----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "path",
    [
        b"@PARAM/param.pck?start=3",
        b"@PARAM/param.pck?withdefaults=2",
        b"@PARAM/param.pckx",
        b"@PARAM/other.pck",
        b"//@PARAM/param.pck",
        b"@SYS/uarts.txt",
        b"/fs/microsd/APM/LOGS/1.BIN",
        b"\xff\xfe",
    ],
)
def test_other_paths_are_file_not_found(path):
    rig = Rig()
    assert nak_code(one(rig, payload(1, 0, OPEN_RO, path))) == FILE_NOT_FOUND
    assert rig.ftp.open_sessions == 0


@pytest.mark.parametrize("opcode", range(6, 14))
def test_writes_are_file_protected(opcode):
    assert nak_code(one(Rig(), payload(1, 0, opcode, PARAM_PATH))) == FILE_PROTECTED


@pytest.mark.parametrize("opcode", [16, 17, 100, 127, 130, 255])
def test_unknown_opcodes(opcode):
    reply = one(Rig(), payload(7, 3, opcode))
    assert nak_code(reply) == UNKNOWN_COMMAND
    assert (reply["seq"], reply["session"], reply["req_opcode"]) == (8, 3, opcode)


def test_none_is_acked_and_client_acks_and_naks_are_not_answered():
    rig = Rig()
    assert one(rig, payload(1, 0, 0))["opcode"] == ACK
    assert ftp(rig, payload(2, 0, ACK)) == [] and ftp(rig, payload(3, 0, NAK)) == []


def test_bad_sizes_offsets_and_sessions():
    rig = Rig()
    assert nak_code(one(rig, payload(1, 0, OPEN_RO, PARAM_PATH, size=240))) == INVALID_DATA_SIZE
    assert nak_code(one(rig, payload(1, 0, OPEN_RO, b""))) == INVALID_DATA_SIZE
    assert nak_code(one(rig, payload(1, 0, LIST, b""))) == INVALID_DATA_SIZE
    assert nak_code(one(rig, payload(1, 0, READ, size=10))) == INVALID_SESSION
    assert nak_code(one(rig, payload(1, 0, BURST))) == INVALID_SESSION
    length = open_file(rig, session=0, seq=3)
    assert nak_code(one(rig, payload(5, 0, READ, size=0))) == INVALID_DATA_SIZE
    assert nak_code(one(rig, payload(7, 0, READ, offset=length, size=10))) == EOF
    assert nak_code(one(rig, payload(9, 0, READ, offset=2**32 - 1, size=10))) == EOF
    assert nak_code(one(rig, payload(11, 0, BURST, offset=length))) == EOF
    assert nak_code(one(rig, payload(13, 1, READ, size=10))) == INVALID_SESSION
    assert one(rig, payload(15, 0, READ, offset=length - 3, size=200))["size"] == 3  # a short read at the end


class _Odd:
    """A message as an odd sender might leave it: a short payload, or none."""

    def __init__(self, payload):
        self.payload = payload

    def get_srcSystem(self):
        return GCS_SYS

    def get_srcComponent(self):
        return GCS_COMP


@pytest.mark.parametrize("body", [[0, 0, 0, 4], [7], [], None, [300], "x"])
def test_short_or_broken_payloads_never_raise(body):
    rig = Rig()
    rig.a.take()
    rig.ftp.handle(_Odd(body), rig.outbox.reply_to(rig.a))
    got = rig.a.take()
    if body == [0, 0, 0, 4]:  # zero-padded: an OpenFileRO without a path
        assert nak_code(fields(got[0].payload)) == INVALID_DATA_SIZE
    elif body == [7]:  # seq 7, opcode 0 (None): ACKed
        assert fields(got[0].payload)["opcode"] == ACK
    else:
        assert got == [] or len(got) == 1


def test_not_for_us_unanswered_and_answered_on_its_own_link():
    rig = Rig()
    rig.b.take()
    assert ftp(rig, payload(5, 0, OPEN_RO, PARAM_PATH), target=(SYSID + 1, COMPID)) == []
    assert len(ftp(rig, payload(5, 0, OPEN_RO, PARAM_PATH))) == 1
    assert rig.b.take() == []


# -- fuzz --------------------------------------------------------------------------------------------------
def check_answer(body: bytes, replies: list[dict]) -> None:
    """Every request but a client's ACK/NAK gets one reply (a burst: a run of them ending in burst_complete),
    with seq + 1, the same session and the request's opcode; a NAK always carries one error byte."""
    seq, session, opcode = struct.unpack_from("<HBB", body)
    if opcode in (ACK, NAK):
        assert replies == []
        return
    assert replies, f"no answer to opcode {opcode}"
    assert [(r["seq"], r["session"], r["req_opcode"]) for r in replies] == [
        ((seq + 1 + k) & 0xFFFF, session, opcode) for k in range(len(replies))
    ]
    if len(replies) > 1 or (opcode == BURST and replies[0]["opcode"] == ACK):
        assert opcode == BURST and len(replies) <= BURST_MAX_REPLIES
        assert all(r["opcode"] == ACK for r in replies) and replies[-1]["burst_complete"] == 1
    if replies[0]["opcode"] == NAK:
        assert replies[0]["size"] == 1 and 1 <= replies[0]["data"][0] <= 10


def test_fuzz_10000_payloads_each_answered_and_ftp_still_works():
    rig = Rig()
    others = [codec(GCS_SYS, GCS_COMP), codec(GCS_SYS, 191), codec(200, 190)]
    codes: Counter = Counter()
    t0 = time.perf_counter()
    for k, body in enumerate(fuzz_payloads(10_000, seed=12)):
        rig.wall_s += 0.01  # requests at 100 Hz of wall time: sessions go idle and expire as they would
        link = rig.a if k % 7 else rig.b
        replies = ftp(rig, body, link=link, mav=others[k % 3])
        check_answer(body, replies)
        if replies and replies[0]["opcode"] == NAK:
            codes[replies[0]["data"][0]] += 1
    elapsed = time.perf_counter() - t0
    assert rig.ftp.open_sessions <= MAX_SESSIONS
    assert {FILE_NOT_FOUND, INVALID_SESSION, UNKNOWN_COMMAND, FILE_PROTECTED, INVALID_DATA_SIZE, EOF} <= set(codes)
    rig.wall_s += SESSION_REUSE_S  # a client that met NoSessionsAvailable retries after a while
    magic, num, total, entries = read_param_pck(burst_download(rig, session=77, seq=5000))
    assert [(n, v) for n, v, _ in entries] == table_entries(rig) and num == total == len(PARAMS)
    print(f"\nFTP fuzz: 10000 requests in {elapsed:.2f} s; NAK codes {dict(sorted(codes.items()))}")
