"""VehicleClient waits judge current messages only, not what queued up on the link while nobody read it.

A fake vehicle on loopback: before the client's first wait it has queued stale telemetry (t = 1..20 s at 3 m).
It answers each TIMESYNC request with a burst of current telemetry (at 6 m, on a clock well past the stale
one), then the TIMESYNC answer, then more current telemetry. A wait that started on the stale messages would
time its vehicle-time limit from t = 1 s and fail at once on the first current message, or accept 3 m from
the stale ones.
"""

from __future__ import annotations

import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_scripts.client import WaitTimeout

from .loopback_vehicle import LoopbackVehicle, connected

pytestmark = pytest.mark.unit  # a fake vehicle on loopback, no processes


class FakeVehicle(LoopbackVehicle):
    def __init__(self, client_port: int) -> None:
        super().__init__(client_port)
        self.t_ms = 40_000
        self.answers = 0
        self.slow_s = 0.0  # wall: a stream of current telemetry this long before each answer (a backlog read slowly)
        self.paced = threading.Event()  # never set: its wait paces the slow stream

    def position(self, t_ms: int, alt_m: float) -> None:
        self.send(self.mav.global_position_int_encode(t_ms, 0, 0, 0, int(alt_m * 1000), 0, 0, 0, 0))
        self.send(self.mav.sim_state_encode(*([0.0] * 15), alt_m, *([0.0] * 5)))

    def current(self, seconds: float) -> None:
        for _ in range(int(seconds * 10)):
            self.t_ms += 100
            self.position(self.t_ms, 6.0)

    def on_message(self, msg) -> None:
        if msg.get_type() == "TIMESYNC" and msg.tc1 == 0:
            end = time.monotonic() + self.slow_s
            while time.monotonic() < end and self.running:
                self.current(0.1)
                self.paced.wait(0.01)  # the fake's send rate, not a synchronisation
            self.current(2.0)
            self.send(self.mav.timesync_encode(self.t_ms * 1_000_000, msg.ts1))
            self.answers += 1
            self.current(3.0)


def stale(vehicle) -> None:
    for k in range(1, 201):  # stale: queued before anyone waits
        vehicle.position(k * 100, 3.0)


@pytest.fixture
def pair():
    with connected(FakeVehicle, stale) as both:
        yield both


def test_wait_starts_on_current_messages(pair):
    client, vehicle = pair
    held = client.wait_altitude(6.0, 0.3, 1.0, vehicle_s=5.0, truth=True, wall_s=10.0)
    assert vehicle.answers >= 1
    assert held.time_s > 40.0 and held.alt_m == pytest.approx(6.0)


def test_stale_messages_do_not_satisfy_a_wait(pair):
    client, vehicle = pair
    with pytest.raises(WaitTimeout, match="true alt 6.00 m"):
        client.wait_altitude(3.0, 0.3, 0.5, vehicle_s=2.0, wall_s=10.0)
    assert vehicle.answers >= 1


def test_catch_up_reads_to_the_marker(pair):
    client, vehicle = pair
    assert client.catch_up(wall_s=5.0)
    # At least up to the first answer (t = 42 s); later if that answer was dropped by a full socket buffer
    # and a re-sent request was answered instead.
    assert client.state.time_s >= 42.0 - 1e-9 and client.state.alt_m == pytest.approx(6.0)


def test_a_vehicle_without_timesync_is_asked_once(pair):
    client, vehicle = pair
    vehicle.running = False  # from now on nobody answers
    vehicle.thread.join(timeout=2.0)
    sent = []
    real_send = client.conn.mav.timesync_send
    client.conn.mav.timesync_send = lambda *a, **k: sent.append(a) or real_send(*a, **k)
    assert not client.catch_up(wall_s=0.3)
    assert client._timesync is False and len(sent) >= 1
    n = len(sent)
    assert not client.catch_up(wall_s=5.0)  # not asked again: it only reads what is there
    assert len(sent) == n


def test_one_unanswered_request_does_not_give_up_on_a_vehicle_that_answered_before(pair):
    client, vehicle = pair
    assert client.catch_up(wall_s=5.0)
    vehicle.running = False
    vehicle.thread.join(timeout=2.0)
    assert not client.catch_up(wall_s=0.3)  # e.g. the vehicle restarting
    assert client._timesync is True


def test_a_vehicle_that_answered_before_is_read_through_to_a_late_answer(pair):
    """What queued up on a busy client's link can take longer to read than ``wall_s``: while messages keep coming,
    a vehicle known to answer gets until ``max_wall_s``."""
    client, vehicle = pair
    assert client.catch_up(wall_s=5.0)
    vehicle.slow_s = 1.5
    assert not client.catch_up(wall_s=0.3, max_wall_s=0.6)  # the cap holds
    assert client._timesync is True
    assert client.catch_up(wall_s=0.3, max_wall_s=20.0)  # read through to the answer
    assert vehicle.answers >= 2


def test_a_vehicle_not_known_to_answer_is_read_through_within_the_probe(pair, monkeypatch):
    client, vehicle = pair
    vehicle.slow_s = 1.5
    monkeypatch.setattr("gcs_scripts.client.CATCH_UP_PROBE_S", 0.6)
    assert not client.catch_up(wall_s=0.3, max_wall_s=20.0)  # past the probe's cap: taken not to answer
    assert client._timesync is False


def test_a_first_answer_behind_a_backlog_is_found(pair):
    client, vehicle = pair
    vehicle.slow_s = 1.5
    assert client.catch_up(wall_s=0.3, max_wall_s=20.0) and client._timesync is True


def test_a_stale_ready_does_not_pass_the_prearm_wait(pair):
    client, vehicle = pair
    ready = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert client.catch_up(wall_s=5.0)  # an empty queue, so the stale SYS_STATUS below is not dropped
    vehicle.send(vehicle.mav.sys_status_encode(ready, ready, ready, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0))  # queued: stale
    with pytest.raises(WaitTimeout, match="pre-arm"):
        client.wait_ready(vehicle_s=2.0, wall_s=10.0)  # the current messages never say ready
