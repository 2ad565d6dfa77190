"""The realtime loop on a fake clock: skipped ticks are counted and the next step covers the time they took."""

import pytest

from autopilot.shell.config import VehicleConfig
from autopilot.shell.loops import run_realtime
from autopilot.shell.scheduler import LoopStats
from autopilot.shell.simclock import SimClock
from autopilot.shell.vehicle import Vehicle

pytestmark = pytest.mark.unit


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def monotonic(self) -> float:
        self.now += 1e-6  # every reading takes a microsecond, so the deadline spin ends
        return self.now

    perf_counter = monotonic

    def sleep(self, s: float) -> None:
        self.now += max(s, 0.0)


def test_skipped_ticks_are_counted_and_the_next_dt_covers_them():
    clock = FakeClock()
    stats = LoopStats(0.01)
    simclock = SimClock(0.01, realtime=True, stats=stats, on_restart=lambda: None)
    steps = []

    class FakeTick:
        def read_latest(self, k):
            return True

        def realtime_step(self, k, dt, fresh):
            steps.append((round(k * 0.01, 6), round(dt, 6)))
            if len(steps) == 3:
                clock.now += 0.025  # this tick's work takes 2.5 periods

    def serve_peers(timeout_s):  # the loop sleeps in select(): no peer speaks
        clock.sleep(timeout_s)
        return False

    end = clock.now + 0.1
    run_realtime(FakeTick(), serve_peers, lambda now: None, lambda: True, clock, simclock, stats, 0, end)
    assert stats.missed == 2
    assert steps[:3] == [(0.0, 0.01), (0.01, 0.01), (0.02, 0.01)]
    assert steps[3] == (0.05, 0.03)  # ticks 3 and 4 skipped: the step after them covers 30 ms
    assert all(dt == 0.01 for _t, dt in steps[4:])
    assert [t for t, _dt in steps] == [0.0, 0.01, 0.02, 0.05, 0.06, 0.07, 0.08, 0.09, 0.1]  # ends at end


def test_the_loop_sleeps_to_each_deadline_and_serves_the_peers_once_a_tick_without_waiting():
    """The wake-up is a sleep to the deadline, as the empty loop that measures the machine's floor sleeps; the peers
    are looked at once a tick, after the step, with no timeout: neither they nor the sim wake the process."""
    clock = FakeClock()
    stats = LoopStats(0.01)
    simclock = SimClock(0.01, realtime=True, stats=stats, on_restart=lambda: None)
    events, t0 = [], clock.now
    sleep = clock.sleep

    def traced_sleep(s):
        sleep(s)
        events.append(("woke", round((clock.now - t0) * 1e3, 3)))

    clock.sleep = traced_sleep

    class FakeTick:
        def read_latest(self, k):
            return True

        def realtime_step(self, k, dt, fresh):
            events.append(("step", k))

    def serve_peers(timeout_s):
        events.append(("serve", timeout_s))
        return False

    end = clock.now + 0.035
    run_realtime(FakeTick(), serve_peers, lambda now: None, lambda: True, clock, simclock, stats, 0, end)
    steps = [e for e in events if e[0] == "step"]
    assert len(steps) == 5  # 0 … 40 ms: the tick at 40 ms ends past the end
    assert [e for e in events if e[0] == "serve"] == [("serve", 0.0)] * 5  # one a tick, never a wait
    woke = [e[1] for e in events if e[0] == "woke"]
    assert len(woke) == 4 and all(abs(w - 10.0 * (i + 1)) < 0.01 for i, w in enumerate(woke))  # at the deadlines
    assert [e[0] for e in events[:4]] == ["step", "serve", "woke", "step"]  # served after the step, then slept


class QueuedSock:
    """The sim socket as a queue of datagrams; counts recv() calls, and the failing ones."""

    def __init__(self) -> None:
        self.queue, self.calls, self.empty_calls = [], 0, 0

    def recv(self, _n: int) -> bytes:
        self.calls += 1
        if not self.queue:
            self.empty_calls += 1
            raise BlockingIOError
        return self.queue.pop(0)


def test_a_tick_reads_the_newest_frame_without_a_failing_recv_when_it_can(tmp_path):
    from autopilot.wire.simlink import SimCodec

    v = Vehicle(
        VehicleConfig(
            sysid=9, rate_hz=100.0, realtime=True, sim_port=9, gcs=[], log_dir=None, state_dir=tmp_path / "state"
        )
    )
    real_sock, sock, codec = v.sim.sock, QueuedSock(), SimCodec()
    v.sim.sock = sock

    def frame(t_ms):
        return codec.sensor_frame(t_ms, 1013.0, 20.0, 400.0, 0.0, 0.0)

    try:
        sock.queue.append(frame(0))
        assert v.tick.read_latest(0)  # the first frame: nothing to compare with, one recv
        assert v.tick.last_frame.time_us == 0 and (sock.calls, sock.empty_calls) == (1, 0)
        for k in range(1, 50):  # one frame per tick: one recv each, never a failing one
            sock.queue.append(frame(10 * k))
            v.tick.read_latest(k)
            assert v.tick.last_frame.time_us == 10_000 * k
        assert (sock.calls, sock.empty_calls) == (50, 0)
        # Ticks 50 and 51 skipped: three frames wait at tick 52, and the tick reads on to the newest.
        sock.queue += [frame(500), frame(510), frame(520)]
        v.tick.read_latest(52)
        assert v.tick.last_frame.time_us == 520_000 and not sock.queue and sock.empty_calls == 0
        # The phases cross: no frame at tick 53 (one failing recv), two at tick 54.
        assert not v.tick.read_latest(53)
        assert sock.empty_calls == 1 and v.tick.last_frame.time_us == 520_000
        sock.queue += [frame(530), frame(540)]
        v.tick.read_latest(54)
        assert v.tick.last_frame.time_us == 540_000 and not sock.queue
        # A sim restart (time goes back): the old-looking frame is read on to the end of the queue.
        sock.queue.append(frame(0))
        v.tick.read_latest(55)
        assert v.tick.last_frame.time_us == 0 and sock.empty_calls == 2
    finally:
        v.sim.sock = real_sock
        v.close()
