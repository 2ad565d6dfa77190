"""``mode = "sitl"`` (issue 14, must-show 3): 8 real lockstep SITL flights on 2 Dask workers, each on an instance of
its own (the launcher's claims: a clash would fail the sim's bind and error the run), and their figures match the
lean closed loop's for the same inputs and seed.

Tolerance: the two fly the same core on the same barometer noise; they differ only by the sim link carrying the
pressure as float32 (about 0.5 mm of altitude) and by the estimator's figures being read from the 10 Hz telemetry
in SITL rather than every tick. So trajectory figures agree to 2 mm (0.05 % of overshoot), event times to one
tick (0.01 s) and estimator figures to 1 cm: all far inside the barometer's 0.05-0.2 m noise. (Measured with the
disturbance observer on: 0.02 mm/s on touchdown, 0.1 mm/s on the climb estimate's RMS, 1.6 mN on thrust. The
estimator's figures leave out the touchdown tick, where the estimate errs by about 0.5 m/s for a tick: it once
weighed one 10 Hz sample in 150 in SITL and one tick in 1500 in the lean loop.)"""

from __future__ import annotations

import tomllib

import pytest

from sim_bridge.batch.lean import LeanFlight
from sim_bridge.sweep.runner import run_sweep
from sim_bridge.sweep.spec import parse

pytestmark = pytest.mark.sitl

SPEC = """
[sweep]
scenario = "land"
runs = 8
seed = 21
mode = "sitl"
[scenario]
alt_m = 4.0
step_s = 7.0
[vary]
"sim.mass" = { uniform = [2.4, 2.6] }
"sim.baro_noise" = { uniform = [0.05, 0.2] }
"sim.gust_n" = { uniform = [-0.5, 0.5] }
"param.ALT_KP" = { uniform = [0.45, 0.6] }
[criteria]
touchdown_speed_mps = "<= 1"
"""
TOL = {
    "overshoot_pct": 0.05,
    "hold_rms_m": 0.002,
    "hold_max_err_m": 0.002,
    "peak_alt_m": 0.002,
    "peak_climb_mps": 0.002,
    "max_thrust_n": 0.01,
    "touchdown_speed_mps": 0.002,
    "time_to_reach_s": 0.0101,
    "rise_time_s": 0.0101,
    "settling_time_s": 0.0101,
    "flight_time_s": 0.0101,
    "est_alt_rms_m": 0.01,
    "est_climb_rms_mps": 0.01,
}


def test_eight_sitl_flights_on_two_workers_match_the_closed_loop(tmp_path):
    spec = parse(tomllib.loads(SPEC))
    res = run_sweep(spec, tmp_path, workers=2, progress=False)
    rows = sorted(res.rows, key=lambda r: r["run"])
    assert [r["error"] for r in rows] == [""] * 8
    assert res.summary["workers"] == 2
    for r in rows:
        inputs = spec.inputs(r["run"])
        lean, _trace = LeanFlight(spec.scenario, inputs.truth, inputs.params, inputs.noise_seed).fly()
        assert r["landed_disarmed"] and lean["landed_disarmed"]
        for metric, tol in TOL.items():
            assert r[metric] == pytest.approx(lean[metric], abs=tol), (r["run"], metric)
    assert len({r["max_thrust_n"] for r in rows}) == 8  # eight different flights


INJECTED = """
[sweep]
scenario = "land"
runs = 1
seed = 4
mode = "sitl"
[scenario]
alt_m = 4.0
step_s = 7.0
[fixed]
"inject.baro.wrong" = 6.0
"""


def test_a_failure_injected_at_a_time_in_sitl_is_the_one_injected_in_process(tmp_path):
    """The injection reaches the sim through the autopilot (its --script, MAV_CMD_INJECT_FAILURE, the sim link) and
    does there what the full in-process loop does: the barometer 15 m wrong from 6 s, the estimate following it."""
    spec = parse(tomllib.loads(INJECTED))
    row = run_sweep(spec, tmp_path, workers=1, progress=False).rows[0]
    assert row["error"] == ""
    inputs = spec.inputs(0)
    flight = LeanFlight(spec.scenario, inputs.truth, inputs.params, inputs.noise_seed, True, inputs.injections)
    in_process, _trace = flight.fly()
    assert in_process["est_alt_max_err_m"] > 10.0
    # forwarded by the autopilot, the failure reaches the sim's frames a tick or two after the in-process one
    assert row["est_alt_max_err_m"] == pytest.approx(in_process["est_alt_max_err_m"], abs=0.5)
    assert row["peak_alt_m"] == pytest.approx(in_process["peak_alt_m"], abs=0.05)
