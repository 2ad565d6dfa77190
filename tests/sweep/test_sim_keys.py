"""Every ``vtol-sim`` option is a sweep key (issue 22, "Sweeps"): the keys are read from the sim's parser, each
reaches the sim's configuration, and the in-process loops fly every field of that configuration; a sweep of
``sim.baro_drift_mps`` flies and changes the result; SITL mode passes the options as ``vtol-sim`` options."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import pytest

from autopilot.core.errors import ConfigError
from autopilot.core.params import ParamSet
from autopilot.wire.dialect import MAV
from sim_bridge.batch import sim_loop
from sim_bridge.batch.lean import LeanFlight, Scenario, flies_lean
from sim_bridge.sim.cli import build_parser
from sim_bridge.sim.config import SimConfig
from sim_bridge.sim.process import Sim
from sim_bridge.sweep import sim_keys
from sim_bridge.sweep.flight import fly_run
from sim_bridge.sweep.sitl_flight import sim_args
from sim_bridge.sweep.spec import SIM_KEYS, load, parse

pytestmark = pytest.mark.unit


def _changed(option: sim_keys.SimOption, now: dict[str, float]) -> float:
    """A value of ``option`` other than its value in ``now`` (else a sweep's default), that the sim accepts."""
    d = now.get(option.name, option.sweep_default)
    if option.kind == "flag":
        return 0.0 if d else 1.0
    if option.name == "rate_hz":
        return 200.0
    if d is None:
        return 3.0  # a time
    if d == 0:
        return 0.1
    return float(d) * (0.5 if option.kind == "float" else 2.0)


def test_every_vtol_sim_option_is_a_sweep_key_that_reaches_the_sim_config():
    """A test reading the parser: an option added to the sim without reaching SimConfig fails here."""
    parser_options = {a.dest for a in build_parser()._actions if a.option_strings}
    assert parser_options - sim_keys.RUN_OPTIONS == set(SIM_KEYS)
    assert {"baro_drift_mps", "baro_walk_m", "wind_sigma_mps", "gps_noise_m", "gps_delay_ms", "gps_fail_at",
            "rng_noise_m", "battery_mah", "baro_fail_at"} <= set(SIM_KEYS)  # fmt: skip
    # every sensor fitted, the wind blowing and a vibration frequency, so that the options of each reach the config
    fitted = {o.name: 0.0 for o in sim_keys.options().values() if o.name.startswith(sim_keys.SENSOR_OFF)}
    fitted |= {"wind_sigma_mps": 1.0, "imu_vib_freq_hz": 80.0}
    base = sim_keys.config(fitted)
    for option in sim_keys.options().values():
        changed = sim_keys.config(fitted | {option.name: _changed(option, fitted)})
        assert changed != base, f"sim.{option.name} ({option.flag}) does not reach SimConfig"


def test_the_in_process_loops_fly_every_field_of_the_sim_config():
    """A SimConfig field that neither says how a process runs nor is flown by the full loop fails here."""
    names = {f.name for f in dataclasses.fields(SimConfig)}
    assert set(sim_loop.RUN_FIELDS) | set(sim_loop.MODELLED_FIELDS) == names
    assert not set(sim_loop.RUN_FIELDS) & set(sim_loop.MODELLED_FIELDS)


def test_a_sweep_defaults_to_the_barometer_alone_and_the_lean_loop():
    base = sim_keys.base_config()
    assert base.gps is None and base.battery is None and base.rangefinder is None
    assert flies_lean(base) and flies_lean(sim_keys.config({"mass": 2.7, "gust_n": 1.0}))
    assert not flies_lean(sim_keys.config({"baro_drift_mps": 0.01}))
    assert not flies_lean(sim_keys.config({"no_gps": 0.0}))
    assert not flies_lean(sim_keys.config({"no_imu": 0.0}))


def test_the_sims_own_checks_refuse_a_value():
    with pytest.raises(ConfigError, match="--gps-delay-ms 5000: use 0 to 1000"):
        sim_keys.config({"gps_delay_ms": 5000.0})


def test_ku_and_drag_reach_the_sim_plant_as_the_lean_flight_builds_it():
    from sim_bridge.batch.lean import lean_plant

    args = ["--ku", "33", "--drag", "1.0", "--mass", "2.2", "--port", "0"]
    sim = Sim(SimConfig.from_args(build_parser().parse_args(args)))
    try:
        lean = lean_plant(sim_keys.config({"ku": 33.0, "drag": 1.0, "mass": 2.2}))
        assert sim.plant.p == lean.p
        assert sim.plant.p.thrust_coeff_n == 33.0 and sim.plant.p.drag_nspm == 1.0
    finally:
        sim.close()


DRIFT = """
[sweep]
scenario = "land"
runs = 2
seed = 3
[scenario]
alt_m = 5.0
hold_s = 3.0
[vary]
"sim.baro_drift_mps" = { values = [0.0, 0.01] }
[criteria]
touchdown_speed_mps = "<= 1"
"""


@pytest.mark.closed_loop
def test_a_sweep_of_baro_drift_flies_the_full_loop_and_changes_the_result():
    spec = parse(tomllib.loads(DRIFT))
    assert spec.full_loop
    still, drifting = fly_run(spec, 0), fly_run(spec, 1)
    assert still["error"] == drifting["error"] == ""
    assert still["sim.baro_drift_mps"] == 0.0 and drifting["sim.baro_drift_mps"] == 0.01
    # 1 cm/s of drift: the estimate follows the barometer away from the truth, and the vehicle with it
    assert drifting["est_alt_rms_m"] > still["est_alt_rms_m"] + 0.05
    assert drifting["hold_rms_m"] > still["hold_rms_m"] + 0.02


@pytest.mark.closed_loop
def test_the_full_loop_flies_what_the_lean_loop_flies_within_what_the_metrics_resolve():
    truth = sim_keys.config({"mass": 2.6, "gust_n": 1.0, "gust_at": 5.0, "gust_for": 2.0})
    sc = Scenario("land", 5.0, 2.0)
    lean, _ = LeanFlight(sc, truth, {}, 11).fly()
    full, _ = LeanFlight(sc, truth, {}, 11, full=True).fly()
    for metric in ("overshoot_pct", "hold_rms_m", "touchdown_speed_mps", "peak_alt_m"):
        assert full[metric] == pytest.approx(lean[metric], abs=0.01), metric


@pytest.mark.closed_loop
def test_the_imu_and_its_errors_reach_the_core_in_process():
    spec = parse(tomllib.loads(DRIFT.replace("sim.baro_drift_mps", "sim.imu_accel_bias_mps2").replace("0.01]", "0.3]")))
    assert not spec.full_loop  # the IMU's errors without the IMU: nothing the lean loop lacks
    doc = tomllib.loads(DRIFT.replace("sim.baro_drift_mps", "sim.imu_accel_bias_mps2").replace("0.01]", "0.3]"))
    doc["fixed"] = {"sim.no_imu": 0.0}
    spec = parse(doc)
    assert spec.full_loop and spec.inputs(1).truth.imu.accel_bias_mps2 == 0.3
    loop = sim_loop.SimLoop(spec.inputs(1).truth, ParamSet(), 1, (sim_loop.Injection(0.5, "accel", "off"),))
    samples = [loop.tick() and loop.imu.read(0.0, loop.k) for _ in range(3)]
    assert samples and loop.imu.failure_type(MAV.FAILURE_UNIT_SENSOR_ACCEL) == 0
    loop.run_for(0.5)
    assert loop.imu.failure_type(MAV.FAILURE_UNIT_SENSOR_ACCEL) == 1  # OFF from 0.5 s
    assert fly_run(spec, 1)["error"] == ""


@pytest.mark.closed_loop
def test_a_failure_injected_at_a_time_changes_the_flight_from_that_time():
    sc = Scenario("land", 5.0, 2.0)
    clean, _ = LeanFlight(sc, seed=4).fly()
    late, _ = LeanFlight(sc, seed=4, injections=(sim_loop.Injection(500.0, "baro", "stuck"),)).fly()
    wrong, _ = LeanFlight(sc, seed=4, injections=(sim_loop.Injection(4.0, "baro", "wrong"),)).fly()
    assert late["hold_rms_m"] == pytest.approx(clean["hold_rms_m"], abs=0.01)  # after the flight: as without
    assert clean["est_alt_max_err_m"] < 0.2 and wrong["est_alt_max_err_m"] > 10.0  # 15 m wrong from the climb on


def test_sitl_mode_passes_the_sim_keys_as_vtol_sim_options(tmp_path):
    doc = tomllib.loads(DRIFT.replace("values = [0.0, 0.01]", "values = [0.02]").replace("runs = 2", "runs = 1"))
    doc["sweep"]["mode"] = "sitl"
    doc["scenario"] = {"alt_m": 5.0, "step_s": 6.0}
    doc["fixed"] = {"sim.no_gps": 0.0, "sim.gps_delay_ms": 200.0, "sim.mass": 2.6, "sim.rate_hz": 200.0}
    spec = parse(doc)
    args = sim_args(spec.inputs(0), tmp_path / "t.csv", 30.0)
    parsed = build_parser().parse_args(args)
    assert parsed.baro_drift_mps == 0.02 and parsed.gps_delay_ms == 200.0 and parsed.mass == 2.6
    assert not parsed.no_gps and parsed.no_battery and parsed.no_rng and parsed.no_imu  # the sensors not fitted
    assert "--rate-hz" not in args  # the instance's rate, given to both processes
    assert parsed.duration == 30.0 and parsed.truth_csv == str(tmp_path / "t.csv")
    # what the sim builds from those options is the run's configuration (the rate aside)
    assert dataclasses.replace(SimConfig.from_args(parsed), rate_hz=200.0, duration_s=None, truth_csv=None) == (
        spec.inputs(0).truth
    )


def test_the_studies_parse_and_the_imu_study_flies_the_imu_in_the_full_loop():
    studies = Path(sim_keys.__file__).parent / "studies"
    specs = {p.stem: load(p) for p in sorted(studies.glob("*.toml"))}
    assert {"robustness", "robustness_matched", "robustness_imu"} <= set(specs)
    assert not specs["robustness"].full_loop and specs["robustness"].inputs(0).truth.imu is None
    imu = specs["robustness_imu"]
    assert imu.full_loop and imu.inputs(0).truth.imu is not None
    # the same vehicles, gusts and noise as the study without the IMU
    assert {k: v for k, v in imu.inputs(7).values.items() if k != "sim.no_imu"} == specs["robustness"].inputs(7).values
    assert imu.inputs(7).noise_seed == specs["robustness"].inputs(7).noise_seed


def test_sitl_mode_sends_the_injections_through_the_autopilots_script():
    from autopilot.shell.cli import parse_script
    from sim_bridge.sweep.sitl_flight import schedule

    doc = tomllib.loads(DRIFT.replace('"sim.baro_drift_mps" = { values = [0.0, 0.01] }', ""))
    doc["sweep"]["mode"] = "sitl"
    doc["scenario"] = {"alt_m": 5.0, "step_s": 6.0}
    doc["fixed"] = {"inject.baro.wrong": 6.0, "inject.accel.off": 7.5}
    inputs = parse(doc).inputs(0)
    script, _duration = schedule(parse(doc).scenario, inputs.injections)
    commands = {t: c for t, c in parse_script(script, 1) if c.command == MAV.MAV_CMD_INJECT_FAILURE}
    assert commands[6.0].p[:2] == (MAV.FAILURE_UNIT_SENSOR_BARO, 4.0)  # FAILURE_TYPE_WRONG
    assert commands[7.5].p[:2] == (MAV.FAILURE_UNIT_SENSOR_ACCEL, 1.0)  # FAILURE_TYPE_OFF


def test_the_full_loop_applies_the_sims_scheduled_faults_on_their_ticks():
    truth = sim_keys.config({"baro_glitch_at": 1.0, "baro_glitch_m": 20.0, "no_gps": 0.0, "gps_fail_at": 1.5,
                             "gps_fail_silent": 1.0})  # fmt: skip
    loop = sim_loop.SimLoop(truth, ParamSet(), 1)
    glitch, gps_silent = {}, {}
    for _ in range(250):
        t = round(loop.time_s, 2)
        loop.tick()
        glitch[t], gps_silent[t] = loop.baro.glitch_m, loop.gps is not None and loop.gps.silent
    assert glitch[0.99] == 0.0 and glitch[1.0] == glitch[1.99] == 20.0 and glitch[2.0] == 0.0  # --baro-glitch-for 1
    assert not gps_silent[1.49] and gps_silent[1.5] and gps_silent[2.49]
