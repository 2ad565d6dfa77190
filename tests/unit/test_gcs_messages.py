"""The smaller services without sockets: the mission protocol's fence and rally answers, TIMESYNC, PING and
SETUP_SIGNING, each packed by a ground station's codec and answered on its own link (MAVLink FTP: test_ftp.py).
"""

import pytest

from autopilot.core.flight import Severity
from autopilot.wire.dialect import MAV

from .shell_rig import COMPID, GCS_COMP, GCS_SYS, SYSID, Rig, of_type, statustexts

pytestmark = pytest.mark.unit

KEY = bytes(range(1, 33))


# -- mission protocol: empty lists (the rest: test_mission_service.py) ---------------------------------
@pytest.mark.parametrize("mission_type", [0, 1, 2])
def test_mission_request_list_answered_by_an_empty_count_of_the_same_type(mission_type):
    rig = Rig()
    rig.b.take()
    got = rig.send(rig.gcs_mav.mission_request_list_encode(SYSID, COMPID, mission_type))
    assert [(m.count, m.mission_type, m.target_system, m.target_component) for m in got] == [
        (0, mission_type, GCS_SYS, GCS_COMP)
    ]
    assert rig.b.take() == []


@pytest.mark.parametrize("mission_type", [1, 2])
def test_fence_and_rally_clear_and_upload_unsupported(mission_type):
    rig = Rig()
    for msg in (
        rig.gcs_mav.mission_clear_all_encode(SYSID, COMPID, mission_type),
        rig.gcs_mav.mission_count_encode(SYSID, COMPID, 3, mission_type),
    ):
        got = rig.send(msg)
        assert [(m.get_type(), m.type, m.mission_type, m.target_system, m.target_component) for m in got] == [
            ("MISSION_ACK", MAV.MAV_MISSION_UNSUPPORTED, mission_type, GCS_SYS, GCS_COMP)
        ]


def test_mission_ack_and_mission_messages_for_others_unanswered():
    rig = Rig()
    assert rig.send(rig.gcs_mav.mission_ack_encode(SYSID, COMPID, MAV.MAV_MISSION_ACCEPTED, 0)) == []
    assert rig.send(rig.gcs_mav.mission_request_list_encode(SYSID + 1, COMPID, 0)) == []


# -- TIMESYNC and PING -----------------------------------------------------------------------------------
def test_timesync_request_answered_with_vehicle_time_in_ns():
    rig = Rig()
    rig.run_for(1.25)
    [ts] = rig.send(rig.gcs_mav.timesync_encode(0, 123456789))
    assert ts.get_type() == "TIMESYNC" and ts.ts1 == 123456789
    assert ts.tc1 == int(rig.core.time_s * 1e9) and ts.tc1 == pytest.approx(1.24e9, abs=1e7)


def test_timesync_reply_ignored():
    rig = Rig()
    rig.run_for(0.5)
    assert rig.send(rig.gcs_mav.timesync_encode(42, 123456789)) == []


def test_ping_request_answered_to_the_sender():
    rig = Rig()
    rig.b.take()
    [ping] = rig.send(rig.gcs_mav.ping_encode(42, 7, 0, 0))
    assert (ping.get_type(), ping.time_usec, ping.seq, ping.target_system, ping.target_component) == (
        "PING",
        42,
        7,
        GCS_SYS,
        GCS_COMP,
    )
    assert rig.b.take() == []


def test_ping_response_ignored():
    rig = Rig()
    assert rig.send(rig.gcs_mav.ping_encode(42, 7, SYSID, COMPID)) == []


# -- SETUP_SIGNING -----------------------------------------------------------------------------------
def setup_signing(rig, target=(SYSID, COMPID)):
    return rig.send(rig.gcs_mav.setup_signing_encode(*target, list(KEY), 1000))


def test_setup_signing_hands_the_key_over_and_reports_the_answer():
    rig = Rig().ready()
    rig.b.take()
    got = setup_signing(rig)
    assert rig.keys == [KEY]
    assert statustexts(got) == [(Severity.NOTICE, "Signing: key set")]
    assert statustexts(rig.b.take()) == [(Severity.NOTICE, "Signing: key set")]


def test_setup_signing_refused_by_the_signing_part_is_a_warning():
    rig = Rig().ready()
    rig.signing_answer = (False, "Signing: no key file")
    assert statustexts(setup_signing(rig)) == [(Severity.WARNING, "Signing: no key file")]
    assert rig.keys == [KEY]


def test_setup_signing_refused_while_armed():
    rig = Rig().armed()
    assert statustexts(setup_signing(rig)) == [(Severity.WARNING, "Signing: disarm first")]
    assert rig.keys == []


def test_setup_signing_for_another_system_ignored():
    rig = Rig().ready()
    assert setup_signing(rig, target=(SYSID + 1, COMPID)) == []
    assert rig.keys == []


def test_a_message_no_service_handles_is_unanswered():
    rig = Rig().ready()
    msg = rig.gcs_mav.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert rig.send(msg) == [] and of_type(rig.b.take(), "STATUSTEXT") == []
