"""The mission protocol's client side (gcs_scripts.mission_protocol) against a fake vehicle on loopback.

The fake keeps a mission as ArduPilot does (seq 0 home), requests items with MISSION_REQUEST_INT or the legacy
MISSION_REQUEST, and can lose messages it sends or receives (every n-th), answer out of order, refuse an item
with a MAV_MISSION_RESULT, or ignore a COUNT once. What the client uploaded is checked on the fake's side.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_scripts import mission_protocol
from gcs_scripts.client import MissionError, VehicleClient
from gcs_scripts.mission_files import MissionItem, home_item, read_plan

from .test_client_catch_up import FakeVehicle

pytestmark = pytest.mark.unit

RE_REQUEST_S = 0.2
EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "missions"


class FakeMissionVehicle(FakeVehicle):
    """The catch-up test's loopback vehicle (socket, codec, thread), serving the mission protocol instead."""

    def __init__(self, client_port: int) -> None:
        super().__init__(client_port)
        self.sock.settimeout(0.02)
        self.mission: list = []
        self.legacy = False
        self.drop_every = 0  # lose every n-th message sent and received
        self.refuse: tuple[int, int] | None = None  # (seq, MAV_MISSION_RESULT)
        self.ignore_counts = 0
        self.shuffle = False
        self._n = 0
        self._upload: dict | None = None
        self.requests = 0

    def _lost(self) -> bool:
        self._n += 1
        return bool(self.drop_every) and self._n % self.drop_every == 0

    def send(self, msg) -> None:
        if not self._lost():
            self.sock.sendto(msg.pack(self.mav), self.dest)

    def _request(self, seq: int) -> None:
        self.requests += 1
        if self.legacy:
            self.send(self.mav.mission_request_encode(255, 190, seq, 0))
        else:
            self.send(self.mav.mission_request_int_encode(255, 190, seq, 0))

    def _serve(self) -> None:
        parser = mavlink.MAVLink(None)
        hb = 0.0
        while self.running:
            now = time.monotonic()
            if now - hb > 0.5:
                hb = now
                for msg in (  # never lost: connecting is not under test
                    self.mav.heartbeat_encode(2, 3, 0, 0, 0),
                    self.mav.mission_current_encode(1 if self.mission else 0, max(len(self.mission) - 1, 0), 2),
                ):
                    self.sock.sendto(msg.pack(self.mav), self.dest)
            up = self._upload
            if up is not None and now - up["asked_at"] > RE_REQUEST_S:
                up["asked_at"] = now
                self._request(up["next"])
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            for msg in parser.parse_buffer(data) or []:
                if not self._lost():
                    self._handle(msg)

    def _handle(self, msg) -> None:
        t = msg.get_type()
        if t == "MISSION_COUNT":
            if self.ignore_counts:
                self.ignore_counts -= 1
                return
            self._upload = {"count": msg.count, "items": {}, "next": 0, "asked_at": time.monotonic()}
            self._request(0)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM") and self._upload is not None:
            up = self._upload
            if msg.seq != up["next"]:
                self._request(up["next"])  # out of order: ask again for the one wanted
                return
            if self.refuse is not None and msg.seq == self.refuse[0]:
                self._upload = None
                self.send(self.mav.mission_ack_encode(255, 190, self.refuse[1], 0))
                return
            up["items"][msg.seq] = msg
            up["next"] += 1
            up["asked_at"] = time.monotonic()
            if up["next"] == up["count"]:
                self.mission = [up["items"][k] for k in range(up["count"])]
                self._upload = None
                self.send(self.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, 0))
            else:
                self._request(up["next"])
        elif t == "MISSION_REQUEST_LIST":
            self.send(self.mav.mission_count_encode(255, 190, len(self.mission), msg.mission_type))
        elif t == "MISSION_REQUEST_INT" and msg.seq < len(self.mission):
            if self.shuffle and msg.seq + 1 < len(self.mission):
                self.send(self._item(msg.seq + 1))  # an unasked item first: the client must skip it
            self.send(self._item(msg.seq))
        elif t == "MISSION_CLEAR_ALL":
            self.mission = []
            self.send(self.mav.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ACCEPTED, 0))

    def _item(self, seq: int):
        m = self.mission[seq]
        fields = [getattr(m, f) for f in m.get_fieldnames()]
        return self.mav.mission_item_int_encode(255, 190, *fields[2:])


@pytest.fixture
def pair(monkeypatch):
    monkeypatch.setattr(mission_protocol, "ITEM_TIMEOUT_S", 0.25)  # the fake answers at once on loopback
    client = VehicleClient("udpin:127.0.0.1:0", timeout_s=5.0)  # any free port: the fake sends to it
    port = client.conn.port.getsockname()[1]
    client.url = f"udpin:127.0.0.1:{port}"
    vehicle = FakeMissionVehicle(port)
    vehicle.thread.start()
    client.connect()
    yield client, vehicle
    vehicle.close()
    client.close()


def mission(n: int = 6) -> list[MissionItem]:
    items = [home_item(47.397742, 8.545594, 488.0)]
    for k in range(1, n + 1):
        items.append(MissionItem(k, 3, 16, param1=k * 0.5, x=473977420, y=85455940, z=float(5 + k)))
    return items


def uploaded(vehicle) -> list[tuple]:
    return [(m.seq, m.command, m.frame, round(m.z, 3), round(m.param1, 3), m.x) for m in vehicle.mission]


def as_tuples(items) -> list[tuple]:
    return [(it.seq, it.command, it.frame, round(it.z, 3), round(it.param1, 3), it.x) for it in items]


def test_upload_download_clear(pair):
    client, vehicle = pair
    items = mission()
    client.mission_upload(items)
    assert uploaded(vehicle) == as_tuples(items)
    assert vehicle.mission[0].get_type() == "MISSION_ITEM_INT"
    down = client.mission_download()
    assert all(a.same_as(b) for a, b in zip(down, items)) and len(down) == len(items)
    client.mission_clear()
    assert vehicle.mission == [] and client.mission_download() == []


def test_upload_answers_legacy_requests_with_item_int(pair):
    client, vehicle = pair
    vehicle.legacy = True
    client.mission_upload(mission(3))
    assert uploaded(vehicle) == as_tuples(mission(3))
    assert {m.get_type() for m in vehicle.mission} == {"MISSION_ITEM_INT"}


def test_upload_and_download_survive_loss_and_disorder(pair):
    client, vehicle = pair
    vehicle.drop_every = 4  # one message in four lost, both ways
    items = mission(8)
    client.mission_upload(items)
    assert uploaded(vehicle) == as_tuples(items)
    vehicle.shuffle = True
    down = client.mission_download()
    assert as_tuples(down) == as_tuples(items)


def test_count_nobody_answered_is_sent_again(pair):
    client, vehicle = pair
    vehicle.ignore_counts = 1
    client.mission_upload(mission(2))
    assert len(vehicle.mission) == 3


def test_refused_item_reports_the_result_name_and_keeps_nothing_new(pair):
    client, vehicle = pair
    client.mission_upload(mission(2))
    before = uploaded(vehicle)
    vehicle.refuse = (2, mavlink.MAV_MISSION_UNSUPPORTED_FRAME)
    with pytest.raises(MissionError) as info:
        client.mission_upload(mission(5))
    assert info.value.result == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    assert "UNSUPPORTED_FRAME" in str(info.value) and "item" in str(info.value)
    assert uploaded(vehicle) == before


def test_silent_vehicle_fails_within_the_retries(pair):
    client, vehicle = pair
    vehicle.ignore_counts = 100
    t0 = time.monotonic()
    with pytest.raises(MissionError, match="no answer") as info:
        client.mission_upload(mission(2))
    assert info.value.result is None and time.monotonic() - t0 < 3.0


def test_the_command_line_uploads_downloads_shows_and_clears(pair, tmp_path, capsys):
    from gcs_scripts import cli

    client, vehicle = pair
    url = client.url
    client.close()  # the command line binds the same port, one command after the other

    def gcs(*argv):
        capsys.readouterr()
        code = cli.main([*argv, "--url", url, "--json", "--timeout", "20"])
        return code, json.loads(capsys.readouterr().out.strip().splitlines()[-1])

    plan = EXAMPLES / "six_items.plan"
    code, up = gcs("mission", "upload", str(plan))
    assert code == 0 and up["items"] == 6 and len(vehicle.mission) == 7
    out = tmp_path / "back.plan"
    code, down = gcs("mission", "download", str(out))
    assert code == 0 and [it["command"] for it in down["items"]][1:] == [22, 16, 19, 30, 16, 21]
    assert all(a.same_as(b) for a, b in zip(read_plan(out).items, read_plan(plan).items))
    code, st = gcs("mission", "status")
    assert code == 0 and st["count"] == 6 and st["seq"] == 1 and st["total"] == 6
    assert st["mission_state"] == "NOT_STARTED"
    vehicle.refuse = (3, mavlink.MAV_MISSION_INVALID_PARAM1)
    code, bad = gcs("mission", "upload", str(EXAMPLES / "do_jump_loop.waypoints"))
    assert code == 1 and bad["result"] == "INVALID_PARAM1" and "INVALID_PARAM1 at item 3" in bad["error"]
    assert len(vehicle.mission) == 7  # the old mission stays
    code, cleared = gcs("mission", "clear")
    assert code == 0 and vehicle.mission == []
    code, bad = gcs("mission", "upload", str(tmp_path / "missing.plan"))
    assert code == 2 and "missing.plan: no such file" in bad["error"]
