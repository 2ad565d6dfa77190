"""The realtime loop on a fake clock: skipped ticks are counted and the next step covers the time they took."""

import types

import pytest

import autopilot.shell.vehicle as vehicle_mod
from autopilot.shell.vehicle import Vehicle, VehicleConfig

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

    def time(self) -> float:
        return 1.7e9 + self.now


def test_skipped_ticks_are_counted_and_the_next_dt_covers_them(tmp_path, monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(vehicle_mod, "time", types.SimpleNamespace(**{n: getattr(clock, n) for n in
                                                                     ("monotonic", "perf_counter", "sleep", "time")}))
    v = Vehicle(VehicleConfig(sysid=9, rate_hz=100.0, realtime=True, sim_port=9, gcs=[], log_dir=None,
                              state_dir=tmp_path / "state"))
    v.sel.select = lambda timeout_s: clock.sleep(timeout_s) or []  # the loop sleeps in select(): no peer speaks
    steps = []

    def step(t_s, frame, dt, fresh):
        steps.append((round(t_s, 6), round(dt, 6)))
        if len(steps) == 3:
            clock.now += 0.025  # this tick's work takes 2.5 periods
    v._step = step
    v._run_realtime(end=clock.now + 0.1)
    v.close()
    assert v.stats.missed == 2
    assert steps[:3] == [(0.0, 0.01), (0.01, 0.01), (0.02, 0.01)]
    assert steps[3] == (0.05, 0.03)  # ticks 3 and 4 skipped: the step after them covers 30 ms
    assert all(dt == 0.01 for _t, dt in steps[4:])
