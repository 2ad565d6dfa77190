"""Parameter microservice protocol, through real pymavlink encoding and parsing (the rig: ``param_rig``).

List, read by name and index, set, refusals and vetoes, targets and malformed messages, as a ground station sees
them. Spec: mavlink.io/en/services/parameter.html. The store and persistence: ``test_param_service_store.py``.
"""

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.core.params import PARAMS, as_real32

from .param_rig import VEHICLE_COMP, VEHICLE_SYS, Link, N, default_wire

pytestmark = pytest.mark.unit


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
