"""Parameter microservice and its persistence, through real pymavlink encoding and parsing.

Every request is packed by a "GCS" MAVLink object and parsed by another before it reaches
``ParamService.handle``; every reply is packed by the vehicle's object and parsed again, so the tests see what
a ground station would (REAL32 rounding, 16-char ids, header ids). Spec: mavlink.io/en/services/parameter.html.
"""

import json
import math
import pathlib
import random
import subprocess
import sys
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.core.params import PARAMS, ParamSet, as_real32
from autopilot.shell.param_service import ParamService, ParamStore, load_into

pytestmark = pytest.mark.unit

VEHICLE_SYS, VEHICLE_COMP = 1, 1
GCS_SYS, GCS_COMP = 255, 190
N = len(PARAMS)
REPO = pathlib.Path(__file__).resolve().parents[2]


class Link:
    """A GCS and a vehicle joined by in-memory byte buffers (like pymavlink's examples/mavtest.py)."""

    def __init__(self, service_kw=None, params=None, gcs_sys=GCS_SYS, gcs_comp=GCS_COMP):
        self.vehicle = mavlink2.MAVLink(None, srcSystem=VEHICLE_SYS, srcComponent=VEHICLE_COMP)
        self.vehicle_rx = mavlink2.MAVLink(None)
        self.texts: list[tuple[int, str]] = []
        self.params = params if params is not None else ParamSet()
        kw = dict(service_kw or {})
        self.service = ParamService(
            self.params, self.vehicle, on_text=lambda sev, text: self.texts.append((sev, text)), **kw
        )
        self.gcs = self.new_gcs(gcs_sys, gcs_comp)

    def new_gcs(self, sysid, compid):
        return Gcs(self, sysid, compid)

    def to_vehicle(self, gcs, msg):
        parsed = self.vehicle_rx.parse_buffer(bytes(msg.pack(gcs.mav)))
        assert parsed and len(parsed) == 1
        return self.service.handle(parsed[0], gcs.on_reply, gcs.on_broadcast)

    def poll_all(self, max_msgs=50, limit_calls=1000):
        for _ in range(limit_calls):
            if not self.service.downloads_pending:
                return
            self.service.poll(max_msgs)
        raise AssertionError("download never finished")


class Gcs:
    def __init__(self, link, sysid, compid):
        self.link = link
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = mavlink2.MAVLink(None)
        self.replies = []
        self.broadcasts = []

    def _wire(self, msg):
        parsed = self.rx.parse_buffer(bytes(msg.pack(self.link.vehicle)))
        assert parsed and len(parsed) == 1
        m = parsed[0]
        assert (m.get_srcSystem(), m.get_srcComponent()) == (VEHICLE_SYS, VEHICLE_COMP)
        return m

    def on_reply(self, msg):
        self.replies.append(self._wire(msg))

    def on_broadcast(self, msg):
        self.broadcasts.append(self._wire(msg))

    def send(self, msg):
        return self.link.to_vehicle(self, msg)

    def request_list(self, target=(VEHICLE_SYS, VEHICLE_COMP)):
        return self.send(self.mav.param_request_list_encode(*target))

    def read(self, name=b"", index=-1, target=(VEHICLE_SYS, VEHICLE_COMP)):
        return self.send(self.mav.param_request_read_encode(*target, name, index))

    def set(self, name, value, target=(VEHICLE_SYS, VEHICLE_COMP)):
        return self.send(self.mav.param_set_encode(*target, name, value, mavlink2.MAV_PARAM_TYPE_REAL32))

    def read_value(self, name):
        """The value as a GCS would learn it: PARAM_REQUEST_READ by name, one PARAM_VALUE back."""
        before = len(self.replies)
        self.read(name.encode())
        new = self.replies[before:]
        assert len(new) == 1 and new[0].param_id == name
        return new[0].param_value


def default_wire(name):
    return as_real32(next(s.default for s in PARAMS if s.name == name))


# --------------------------------------------------------------------------------------------- protocol


def test_full_list_every_index_once_in_table_order():
    link = Link()
    assert link.gcs.request_list()
    assert link.gcs.replies == []  # nothing until poll: the download is paced
    link.poll_all()
    got = link.gcs.replies
    assert [m.get_type() for m in got] == ["PARAM_VALUE"] * N
    assert [m.param_index for m in got] == list(range(N))
    assert [m.param_id for m in got] == [s.name for s in PARAMS]
    assert len({m.param_id for m in got}) == N
    assert {m.param_count for m in got} == {N}
    assert {m.param_type for m in got} == {mavlink2.MAV_PARAM_TYPE_REAL32}
    assert [m.param_value for m in got] == [as_real32(s.default) for s in PARAMS]
    assert link.gcs.broadcasts == []
    link.service.poll()
    assert len(got) == N  # finished downloads send nothing more


def test_poll_is_paced_and_a_new_list_restarts_the_download():
    link = Link()
    link.gcs.request_list()
    link.service.poll(max_msgs=7)
    assert [m.param_index for m in link.gcs.replies] == list(range(7))
    link.service.poll(max_msgs=0)
    assert len(link.gcs.replies) == 7
    link.gcs.request_list()  # same requester: restart from index 0
    link.service.poll(max_msgs=3)
    assert [m.param_index for m in link.gcs.replies[7:]] == [0, 1, 2]
    link.poll_all(max_msgs=4)
    assert [m.param_index for m in link.gcs.replies[7:]] == list(range(N))


def test_two_requesters_share_the_budget_and_both_complete():
    link = Link()
    other = link.new_gcs(254, 191)
    link.gcs.request_list()
    other.request_list()
    calls = 0
    while link.service.downloads_pending:
        before = len(link.gcs.replies) + len(other.replies)
        link.service.poll(max_msgs=5)
        assert len(link.gcs.replies) + len(other.replies) - before <= 5
        calls += 1
        assert calls < 100
    for gcs in (link.gcs, other):
        assert sorted(m.param_index for m in gcs.replies) == list(range(N))


def test_read_by_name_and_by_index():
    link = Link()
    link.gcs.read(b"VEH_MASS")
    link.gcs.read(b"IGNORED_NAME", index=3)  # index given: the name is ignored
    a, b = link.gcs.replies
    assert (a.param_id, a.param_index, a.param_count) == (
        "VEH_MASS",
        PARAMS.index(next(s for s in PARAMS if s.name == "VEH_MASS")),
        N,
    )
    assert a.param_value == default_wire("VEH_MASS")
    assert (b.param_id, b.param_index) == (PARAMS[3].name, 3)
    assert b.param_value == as_real32(PARAMS[3].default)
    assert link.texts == []


@pytest.mark.parametrize("name,index", [(b"NO_SUCH_PARAM", -1), (b"", N), (b"", 999), (b"", -2)])
def test_read_unknown_sends_no_value_but_says_why(name, index):
    link = Link()
    assert link.gcs.read(name, index)
    assert link.gcs.replies == [] and link.gcs.broadcasts == []
    ((severity, text),) = link.texts
    assert severity == mavlink2.MAV_SEVERITY_WARNING
    assert ("unknown" in text) if index == -1 else (f"index {index}" in text)


def test_set_broadcasts_new_value_and_read_confirms_it():
    link = Link()
    assert link.gcs.set(b"ALT_KP", 0.7)
    assert link.gcs.replies == []
    (echo,) = link.gcs.broadcasts
    assert (echo.param_id, echo.param_value, echo.param_type) == (
        "ALT_KP",
        as_real32(0.7),
        mavlink2.MAV_PARAM_TYPE_REAL32,
    )
    assert (echo.param_index, echo.param_count) == ([s.name for s in PARAMS].index("ALT_KP"), N)
    assert link.gcs.read_value("ALT_KP") == as_real32(0.7)
    assert link.texts == []


def test_integer_parameter_is_rounded_and_still_real32():
    link = Link()
    link.gcs.set(b"FS_GCS_ENABLE", 1.6)
    (echo,) = link.gcs.broadcasts
    assert echo.param_value == 2.0 and echo.param_type == mavlink2.MAV_PARAM_TYPE_REAL32


@pytest.mark.parametrize("value", [10.5, -0.1, math.nan, math.inf, -math.inf])
def test_rejected_set_echoes_unchanged_value_with_a_reason(value):
    link = Link()
    link.gcs.set(b"ALT_KP", 0.9)  # a non-default old value, so an echo of the default would be caught
    link.gcs.broadcasts.clear()
    link.gcs.set(b"ALT_KP", value)
    assert link.gcs.broadcasts == []
    (echo,) = link.gcs.replies
    assert (echo.param_id, echo.param_value) == ("ALT_KP", as_real32(0.9))
    ((severity, text),) = link.texts
    assert severity == mavlink2.MAV_SEVERITY_WARNING and "ALT_KP" in text and "\n" not in text
    assert link.gcs.read_value("ALT_KP") == as_real32(0.9)


def test_vetoed_set_echoes_unchanged_value_with_the_veto_reason():
    calls = []

    def can_write(name, value):
        calls.append((name, value))
        return (False, f"{name}: not while armed") if name == "VEH_MASS" else (True, "")

    link = Link({"can_write": can_write})
    link.gcs.set(b"VEH_MASS", 3.0)
    (echo,) = link.gcs.replies
    assert echo.param_value == default_wire("VEH_MASS") and link.gcs.broadcasts == []
    assert link.texts == [(mavlink2.MAV_SEVERITY_WARNING, "refused: VEH_MASS: not while armed")]
    link.gcs.set(b"ALT_KD", 2.0)
    assert link.gcs.broadcasts[-1].param_value == 2.0
    assert calls == [("VEH_MASS", 3.0), ("ALT_KD", 2.0)]


def test_set_unknown_name_sends_only_a_statustext():
    link = Link()
    assert link.gcs.set(b"ABCDEFGHIJKLMNOP", 1.0)  # 16 chars, so no NUL on the wire
    assert link.gcs.replies == [] and link.gcs.broadcasts == []
    ((severity, text),) = link.texts
    assert severity == mavlink2.MAV_SEVERITY_WARNING and "ABCDEFGHIJKLMNOP" in text


def test_name_after_nul_is_ignored_and_garbage_bytes_do_not_raise():
    link = Link()
    link.gcs.set(b"ALT_KI\x00\xff\xfejunk", 0.2)
    assert link.gcs.broadcasts[-1].param_id == "ALT_KI" and link.gcs.broadcasts[-1].param_value == as_real32(0.2)
    assert link.gcs.set(b"\xff\xfe\x80\x00", 1.0)
    assert link.gcs.read(b"\xc3\x28ALT", -1)
    assert len(link.texts) == 2 and link.gcs.replies == []


@pytest.mark.parametrize("target", [(2, VEHICLE_COMP), (VEHICLE_SYS, 42), (7, 0)])
def test_messages_for_another_target_are_claimed_but_ignored(target):
    link = Link()
    assert link.gcs.request_list(target)
    assert link.gcs.read(b"ALT_KP", target=target)
    assert link.gcs.set(b"ALT_KP", 0.8, target=target)
    link.service.poll()
    assert link.gcs.replies == [] and link.gcs.broadcasts == [] and link.texts == []
    assert link.gcs.read_value("ALT_KP") == default_wire("ALT_KP")


def test_broadcast_targets_are_ours():
    link = Link()
    link.gcs.set(b"ALT_KP", 0.8, target=(0, 0))
    assert link.gcs.broadcasts[-1].param_value == as_real32(0.8)
    link.gcs.request_list(target=(VEHICLE_SYS, 0))
    link.poll_all()
    assert len(link.gcs.replies) == N


def test_non_parameter_and_malformed_messages():
    link = Link()
    hb = link.gcs.mav.heartbeat_encode(6, 8, 0, 0, 0)
    assert link.gcs.send(hb) is False

    class Bare:  # a PARAM_SET with no fields at all
        def get_type(self):
            return "PARAM_SET"

    class Garbage(Bare):
        target_system, target_component, param_id, param_value = 1, 1, 12345, "x"

    assert link.service.handle(Bare(), link.gcs.on_reply, link.gcs.on_broadcast) is True
    assert link.service.handle(Garbage(), link.gcs.on_reply, link.gcs.on_broadcast) is True
    assert link.service.handle(object(), link.gcs.on_reply, link.gcs.on_broadcast) is False
    assert link.gcs.replies == [] and link.gcs.broadcasts == []


# --------------------------------------------------------------------------------------------- persistence


def test_set_persists_and_load_into_restores(tmp_path):
    path = tmp_path / "params.json"
    store = ParamStore(path)
    link = Link({"store": store})
    link.gcs.set(b"ALT_KP", 0.7)
    link.gcs.set(b"TKOFF_ALT", 25.0)
    link.gcs.set(b"ALT_KI", 9.0)  # refused: must not reach the file
    assert store.close(timeout_s=2.0)
    stored = json.loads(path.read_text())["values"]
    assert stored == {"ALT_KP": as_real32(0.7), "TKOFF_ALT": 25.0}  # only non-defaults are kept

    restored = ParamSet()
    assert load_into(restored, ParamStore(path)) == []
    fresh = Link(params=restored)
    assert fresh.gcs.read_value("ALT_KP") == as_real32(0.7)
    assert fresh.gcs.read_value("TKOFF_ALT") == 25.0
    assert fresh.gcs.read_value("ALT_KI") == default_wire("ALT_KI")


def test_missing_file_is_not_a_warning(tmp_path):
    assert ParamStore(tmp_path / "none.json").load() == ({}, None)


@pytest.mark.parametrize("content", [b"{not json", b"", b"\xff\xfe\x00garbage", b"[1, 2]", b'{"values": 3}'])
def test_corrupt_file_is_set_aside_with_a_warning(tmp_path, content):
    path = tmp_path / "params.json"
    path.write_bytes(content)
    params = ParamSet()
    warnings = load_into(params, ParamStore(path))
    assert len(warnings) == 1 and "params.json.corrupt-1" in warnings[0] and "\n" not in warnings[0]
    assert not path.exists()
    assert (tmp_path / "params.json.corrupt-1").read_bytes() == content  # kept for a post-mortem
    assert params.as_dict() == ParamSet().as_dict()
    path.write_bytes(content)
    values, warning = ParamStore(path).load()
    assert values == {} and "corrupt-2" in warning
    assert (tmp_path / "params.json.corrupt-1").read_bytes() == content


def test_invalid_entries_are_dropped_and_the_rest_kept(tmp_path):
    path = tmp_path / "params.json"
    good = ParamStore(path)
    good.save({"ALT_KP": 0.6})
    doc = json.loads(path.read_text())
    doc["values"].update({"NOPE": 1.0, "ALT_KI": 99.0, "ALT_KD": "2", "VEH_KU": True, "LAND_SPEED": 90.0})
    path.write_text(json.dumps(doc))
    values, warning = ParamStore(path).load()
    assert values == {"ALT_KP": as_real32(0.6), "LAND_SPEED": 90.0}
    for name in ("NOPE", "ALT_KI", "ALT_KD", "VEH_KU"):
        assert name in warning
    assert path.exists()  # a partly valid file is not set aside


def test_writer_coalesces_a_burst_and_never_blocks(tmp_path):
    path = tmp_path / "params.json"
    store = ParamStore(path)
    gate = threading.Event()
    writes = []
    real_save = store.save

    def slow_save(values):
        gate.wait(5.0)
        writes.append(values)
        real_save(values)

    store.save = slow_save
    for i in range(200):
        store.save_async({"TKOFF_ALT": float(i + 1)})  # returns although the writer is stuck: never blocks
    assert not store.flush(timeout_s=0.01)  # the writer is stuck on the first snapshot
    gate.set()
    assert store.flush(timeout_s=2.0)
    assert json.loads(path.read_text())["values"] == {"TKOFF_ALT": 200.0}
    assert len(writes) <= 3 and writes[-1] == {"TKOFF_ALT": 200.0}
    assert store.close()


def test_writer_puts_a_change_on_disk_promptly(tmp_path):
    path = tmp_path / "params.json"
    store = ParamStore(path)
    store.start_writer()
    t0 = time.monotonic()
    store.save_async({"ALT_MAX": 50.0})
    on_disk = False
    while not on_disk and time.monotonic() - t0 < 10.0:  # a timeout, not a speed requirement
        on_disk = path.exists() and json.loads(path.read_text())["values"] == {"ALT_MAX": 50.0}
    assert on_disk  # without flush(): the writer thread puts it on disk by itself
    store.close()


def test_write_failure_is_reported_as_statustext(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    store = ParamStore(blocker / "params.json")  # its folder cannot be created
    link = Link({"store": store})
    link.gcs.set(b"ALT_KP", 0.7)
    assert link.gcs.broadcasts[-1].param_value == as_real32(0.7)  # the set itself still applies
    assert store.flush(timeout_s=2.0) is False
    link.service.poll()
    assert [sev for sev, _ in link.texts] == [mavlink2.MAV_SEVERITY_ERROR]
    link.service.poll()
    assert len(link.texts) == 1  # reported once
    store.close()


_CHILD = """
import pathlib, sys
from autopilot.shell.param_service import ParamStore
store = ParamStore(pathlib.Path(sys.argv[1]))
gen = int(sys.argv[2])
while True:
    gen += 1
    other = float(1 + gen % 999)
    store.save({"KF_GATE": float(gen), "VEH_KU": other, "TKOFF_ALT": other, "ALT_MAX": other, "RTL_ALT": other})
    print(gen, flush=True)
"""


def test_sigkill_at_random_moments_never_leaves_a_torn_file(tmp_path):
    path = tmp_path / "params.json"
    rng = random.Random(20240611)
    for run in range(20):
        base = run * 40_000
        child = subprocess.Popen(
            [sys.executable, "-c", _CHILD, str(path), str(base)], cwd=REPO, stdout=subprocess.PIPE, text=True
        )
        try:
            last_done = 0
            for _ in range(rng.randint(1, 25)):
                last_done = int(child.stdout.readline())
        finally:
            child.kill()  # SIGKILL, mid-save most of the time
            child.wait(5.0)
            child.stdout.close()
        values, warning = ParamStore(path).load()
        assert warning is None, warning
        assert set(values) == {"KF_GATE", "VEH_KU", "TKOFF_ALT", "ALT_MAX", "RTL_ALT"}
        gen = int(values["KF_GATE"])
        assert last_done <= gen < base + 40_000  # a save that returned is on disk; nothing from older runs
        other = float(1 + gen % 999)
        assert values == {
            "KF_GATE": float(gen),
            "VEH_KU": other,
            "TKOFF_ALT": other,
            "ALT_MAX": other,
            "RTL_ALT": other,
        }
        assert list(tmp_path.glob(".params.json.*.tmp")) == []  # load removed a killed writer's temp file
