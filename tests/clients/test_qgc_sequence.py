"""QGroundControl's connect sequence over pymavlink (no QGC binary), on the UDP port QGC listens on.

QGC, after the first HEARTBEAT: requests AUTOPILOT_VERSION (MAV_CMD_REQUEST_MESSAGE 148), downloads all
parameters (PARAM_REQUEST_LIST, re-reading missing indices), then asks for the mission, fence and rally
lists (MISSION_REQUEST_LIST, mission_type 0, 1, 2), each answered by a MISSION_COUNT of the same type. The
issue requires the whole sequence in under 3 s of wall time; each step's time is printed. This is the sequence of
QGC's generic plugin, which it picks for MAV_AUTOPILOT_GENERIC: the vehicle runs ``--identity generic``.
"""

from __future__ import annotations

import os
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

pytestmark = pytest.mark.clients

QGC_SYSID, QGC_COMPID = 255, mavlink.MAV_COMP_ID_MISSIONPLANNER  # QGC's identity on the link
SEQUENCE_LIMIT_S = 3.0
STEP_TIMEOUT_S = 10.0  # per step, so a missing reply fails with its name rather than hanging


class Gcs:
    def __init__(self, url: str) -> None:
        self.conn = mavutil.mavlink_connection(
            url, source_system=QGC_SYSID, source_component=QGC_COMPID, dialect="ardupilotmega"
        )
        self.sysid = None
        self._hb = 0.0

    def heartbeat(self) -> None:
        now = time.monotonic()
        if now - self._hb >= 1.0:
            self._hb = now
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, pred, timeout_s: float, what: str):
        """The next message from the vehicle satisfying ``pred`` within ``timeout_s`` of wall time."""
        end = time.monotonic() + timeout_s
        while True:
            self.heartbeat()
            left = end - time.monotonic()
            if left <= 0:
                pytest.fail(f"QGC sequence: no {what} within {timeout_s:g} s", pytrace=False)
            msg = self.conn.recv_match(blocking=True, timeout=min(left, 0.2))
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if self.sysid is not None and msg.get_srcSystem() != self.sysid:
                continue
            if pred(msg):
                return msg


def to_us(msg) -> bool:
    return msg.target_system == QGC_SYSID and msg.target_component == QGC_COMPID


def test_qgc_connect_sequence_under_3s(sitl_factory):
    vehicle = sitl_factory(speed=1.0, connect=False, autopilot_args=["--identity", "generic"])
    gcs = Gcs(vehicle.urls["gcs"])
    try:
        hb = gcs.recv(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, 30, "HEARTBEAT")
        gcs.sysid = sysid = hb.get_srcSystem()
        assert sysid == vehicle.sysid and hb.autopilot == mavlink.MAV_AUTOPILOT_GENERIC
        steps: dict[str, float] = {}
        t0 = time.monotonic()

        # 1. AUTOPILOT_VERSION by MAV_CMD_REQUEST_MESSAGE: an ACCEPTED COMMAND_ACK to us, and the message.
        gcs.conn.mav.command_long_send(
            sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
        )
        got = {}
        while len(got) < 2:
            m = gcs.recv(
                lambda m: (
                    (m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE)
                    or m.get_type() == "AUTOPILOT_VERSION"
                ),
                STEP_TIMEOUT_S,
                "COMMAND_ACK or AUTOPILOT_VERSION",
            )
            got[m.get_type()] = m
        ack, version = got["COMMAND_ACK"], got["AUTOPILOT_VERSION"]
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and to_us(ack)
        assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        steps["AUTOPILOT_VERSION"] = time.monotonic() - t0

        # 2. Full parameter download, missing indices re-read one by one as QGC does.
        gcs.conn.mav.param_request_list_send(sysid, 1)
        params: dict[int, str] = {}
        count = None
        end = time.monotonic() + STEP_TIMEOUT_S
        while count is None or len(params) < count:
            if time.monotonic() > end:
                pytest.fail(f"QGC sequence: parameter download incomplete, {len(params)} of {count}", pytrace=False)
            gcs.heartbeat()
            left = min(0.5, end - time.monotonic())
            m = gcs.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=max(left, 0.01))
            if m is None:  # a pause in the stream: ask again for what is missing
                if count is None:
                    gcs.conn.mav.param_request_list_send(sysid, 1)
                for i in range(count or 0):
                    if i not in params:
                        gcs.conn.mav.param_request_read_send(sysid, 1, b"", i)
                continue
            if m.get_srcSystem() != sysid:
                continue
            assert count is None or m.param_count == count, "param_count changed during the download"
            count = m.param_count
            assert 0 <= m.param_index < count and m.param_type == mavlink.MAV_PARAM_TYPE_REAL32
            params[m.param_index] = m.param_id
        assert count > 0 and len(set(params.values())) == count and "ALT_KP" in params.values()
        steps[f"PARAM_REQUEST_LIST ({count} params)"] = time.monotonic() - t0

        # 3. Mission, fence and rally lists: a MISSION_COUNT of the same type, addressed to us.
        for mission_type, name in (
            (mavlink.MAV_MISSION_TYPE_MISSION, "mission"),
            (mavlink.MAV_MISSION_TYPE_FENCE, "fence"),
            (mavlink.MAV_MISSION_TYPE_RALLY, "rally"),
        ):
            gcs.conn.mav.mission_request_list_send(sysid, 1, mission_type)
            m = gcs.recv(
                lambda m, mt=mission_type: m.get_type() == "MISSION_COUNT" and m.mission_type == mt,
                STEP_TIMEOUT_S,
                f"MISSION_COUNT for the {name} list (type {mission_type})",
            )
            assert to_us(m) and m.count == 0
            steps[f"MISSION_COUNT {name}"] = time.monotonic() - t0
        total = time.monotonic() - t0
    finally:
        gcs.conn.close()
    print("\nQGC connect sequence (wall seconds since the first HEARTBEAT):")
    for what, t in steps.items():
        print(f"  {what:32s} {t:.3f}")
    print(f"  total {total:.3f} s (limit {SEQUENCE_LIMIT_S:g} s)")
    assert total < SEQUENCE_LIMIT_S, f"QGC connect sequence took {total:.2f} s of wall time"
