"""``vtol-sweep --bench`` (issue 14, must-show 5): it reports runs/s with 1 and 2 workers, the speed-up and one
worker's real-time factor of a 60 s lean flight. The figures themselves depend on the machine (docs/performance.md
holds them): here only that they are measured and consistent."""

from __future__ import annotations

import json

import pytest

from sim_bridge.sweep import cli
from sim_bridge.sweep.bench import FLIGHT_S, realtime_factor

pytestmark = pytest.mark.closed_loop


def test_realtime_factor_of_a_60_s_flight():
    r = realtime_factor(repeats=1)
    assert abs(r["vehicle_s"] - FLIGHT_S) < 1.0  # the flight really lasts 60 s of vehicle time
    assert r["realtime_factor"] > 1.0


def test_bench_json(capsys):
    assert cli.main(["--bench", "--bench-runs", "16", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["runs"] == 16 and out["runs_per_s_1_worker"] > 0 and out["runs_per_s_2_workers"] > 0
    assert out["speedup"] == pytest.approx(out["runs_per_s_2_workers"] / out["runs_per_s_1_worker"])
    assert 1.0 < out["sweep_realtime_factor_per_worker_2"] and 1.0 < out["sweep_realtime_factor_per_worker_1"]
    assert "x real time" in out["text"]
