"""``mode = "sitl"``: one run as a real two-process lockstep flight (``vtol-sim`` + ``vtol-autopilot``).

The instance comes from the launcher's claims (a lock file per instance, its ports checked free), so runs on
several workers, tests and ``vtol-sitl`` never share ports. The flight is the autopilot's ``--script``
(arm, take off, optionally land, at fixed vehicle times: the fixed schedule of
:class:`~sim_bridge.batch.lean.Scenario`), the sim runs ``--duration`` and stops; its options are the run's
``sim.*`` values (:func:`~.sim_keys.argv`: the barometer alone unless a ``sim.no_SENSOR`` key is 0, as
in-process). ``param.*`` inputs go in the instance's parameter file before the autopilot starts, as values a ground
station had set would. The figures come from the sim's per-tick truth (``--truth-csv``: altitude, climb,
the command applied) and, for the estimator's, from the autopilot's .tlog (LOCAL_POSITION_NED against the
SIM_STATE truth of the same log, as ``vtol-gcs analyze`` reads them).
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from autopilot.core.model import GRAVITY_MPS2
from autopilot.core.params import ParamSet
from autopilot.wire.param_file import PARAM_FILE_NAME, param_document
from sim_bridge.batch.flight_metrics import FlightRecord, flight_metrics
from sim_bridge.batch.lean import ARM_AT_S, ENVELOPE_EVERY_S, TAKEOFF_AT_S, Scenario
from sim_bridge.batch.sim_loop import Injection
from sim_bridge.sitl.instances import claim_instance
from sim_bridge.sitl.launcher import Instance

from . import sim_keys
from .spec import RunInputs

FIRST_INSTANCE = 1
WALL_TIMEOUT_S = 300.0
LAND_EXTRA_S = 15.0  # after the land command: the descent at LAND_SPEED plus the land detector and disarm


def schedule(sc: Scenario, injections: tuple[Injection, ...] = ()) -> tuple[str, float]:
    """(the autopilot's --script, the sim's --duration) of the fixed schedule; the injections go to the sim as
    MAV_CMD_INJECT_FAILURE through the autopilot, as a ground station's would."""
    land_at = TAKEOFF_AT_S + sc.step_s
    script = ",".join([f"arm@{ARM_AT_S:g},takeoff:{sc.alt_m:g}@{TAKEOFF_AT_S:g}"] + [i.script_item for i in injections])
    if sc.kind != "land":
        return script, land_at
    return script + f",land@{land_at:g}", land_at + sc.alt_m / 0.3 + LAND_EXTRA_S


def sim_args(inputs: RunInputs, truth_csv: Path, duration_s: float) -> list[str]:
    """``vtol-sim`` options of the run's ``sim.*`` inputs (sim.NAME is --NAME; the rate is the instance's)."""
    args = ["--truth-csv", str(truth_csv), "--duration", f"{duration_s:g}"]
    return args + sim_keys.argv(inputs.sim, skip=frozenset({"rate_hz"}))


def _estimates(tlog: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time s, estimated altitude m, estimated climb m/s) of the log's LOCAL_POSITION_NED (NED: z down)."""
    from gcs_scripts.tlogframes import messages

    t, alt, climb = [], [], []
    for msg in messages(tlog, ["LOCAL_POSITION_NED"]):
        t.append(msg.time_boot_ms / 1000.0)
        alt.append(-msg.z)
        climb.append(-msg.vz)
    return np.asarray(t), np.asarray(alt), np.asarray(climb)


def metrics_of(
    sc: Scenario, truth_csv: Path, tlog: Path, ku_model: float, thrust_limit_n: float
) -> tuple[dict, list, float]:
    """(figures, 10 Hz altitude from takeoff, vehicle time flown s) of one SITL flight."""
    data = np.loadtxt(truth_csv, delimiter=",", skiprows=1, ndmin=2)
    t, alt, climb, u = data[:, 0], data[:, 1], data[:, 2], data[:, 3]
    dt = float(t[1] - t[0])
    k0 = int(round(TAKEOFF_AT_S / dt))
    rec = FlightRecord(dt_s=dt, target_m=sc.alt_m, band_pct=sc.band_pct, hold_from_reach=sc.kind == "hold")
    rec.takeoff_k, rec.step_end_k, rec.n = k0, min(len(t), int(round((TAKEOFF_AT_S + sc.step_s) / dt))), len(t)
    rec.alt, rec.climb, rec.u = alt, climb, u
    rec.est_alt, rec.est_climb = alt, climb  # replaced below by the telemetry's figures
    rec.ku_model, rec.thrust_limit_n = ku_model, thrust_limit_n
    rec.landed_disarmed = bool(u[-1] == 0.0 and alt[-1] <= 1e-3)
    m = flight_metrics(rec, landing=sc.kind == "land")
    te, ea, ec = _estimates(tlog)
    t_end = TAKEOFF_AT_S + (m["flight_time_s"] if m["flight_time_s"] is not None else t[-1])
    w = (te >= TAKEOFF_AT_S) & (te < t_end)  # touchdown excluded, as in flight_metrics
    d_alt = ea[w] - np.interp(te[w], t, alt)
    d_climb = ec[w] - np.interp(te[w], t, climb)
    m["est_alt_rms_m"] = float(np.sqrt(np.mean(d_alt**2))) if len(d_alt) else None
    m["est_climb_rms_mps"] = float(np.sqrt(np.mean(d_climb**2))) if len(d_climb) else None
    m["est_alt_max_err_m"] = float(np.max(np.abs(d_alt))) if len(d_alt) else None
    every = max(1, round(ENVELOPE_EVERY_S / dt))
    return m, alt[k0::every].tolist(), len(t) * dt


def fly_sitl(sc: Scenario, inputs: RunInputs) -> tuple[dict, list, float]:
    if not sc.step_s > 0:
        raise ValueError('mode = "sitl" flies a fixed schedule: give [scenario] step_s')
    truth, params = inputs.truth, inputs.params
    if inputs.injections:
        params = {"SIM_FAIL_EN": 1.0} | params  # the autopilot forwards injections only when enabled
    table = ParamSet(params)  # out-of-range values are refused here, as PARAM_SET would
    script, duration_s = schedule(sc, inputs.injections)
    instance, lock = claim_instance(FIRST_INSTANCE, 99)
    root = Path(tempfile.mkdtemp(prefix=f"vtol-sweep-{instance}-"))
    try:
        state = root / "state"
        state.mkdir()
        (state / PARAM_FILE_NAME).write_text(json.dumps(param_document(params)), encoding="utf-8")
        truth_csv = root / "truth.csv"
        proc = Instance(
            instance,
            root / "logs",
            state,
            seed=inputs.noise_seed,
            rate_hz=truth.rate_hz,
            sim_args=sim_args(inputs, truth_csv, duration_s),
            autopilot_args=["--script", script],
        )
        proc.start()
        try:
            code = proc.procs["sim"].wait(WALL_TIMEOUT_S)
        finally:
            proc.stop()
        if code != 0:
            raise RuntimeError(f"vtol-sim exited {code}: {proc.tail('sim', 1)}")
        tlogs = sorted((root / "logs").glob("*.tlog"))
        if not tlogs:
            raise RuntimeError(f"the autopilot wrote no .tlog: {proc.tail('autopilot', 1)}")
        model_ku, mass, gmax = table["VEH_KU"], table["VEH_MASS"], table["THR_MAX_G"]
        thrust_limit_n = gmax * mass * GRAVITY_MPS2 if math.isfinite(mass) else 0.0
        return metrics_of(sc, truth_csv, tlogs[-1], model_ku, thrust_limit_n)
    finally:
        lock.close()
        shutil.rmtree(root, ignore_errors=True)
