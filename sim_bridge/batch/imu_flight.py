"""The demo's flight (take off to 10 m, hold 5 s, land) in process with the sim's IMU, on a vehicle that may differ
from the autopilot's model, with the demo's figures: ``python -m sim_bridge.batch.imu_flight --mass 3 --gust 3``.

The same flight as the sweep's ``land`` scenario (:mod:`.lean`), on :class:`~.closed_loop.ClosedLoop` so the IMU
(:mod:`sim_bridge.plant.imu`) feeds the core; with ``imu=None`` it is the filter predicting from the thrust model.
A failure may be injected into the IMU at a vehicle time (``fail=(unit, type, at_s)``).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from autopilot.core.params import ParamSet
from sim_bridge.plant.baro import BaroConfig
from sim_bridge.plant.dynamics import PlantParams
from sim_bridge.plant.faults import SensorFaults
from sim_bridge.plant.imu import ImuConfig

from .closed_loop import ClosedLoop
from .flight_metrics import FlightRecord, flight_metrics

DEFAULT_IMU = ImuConfig()
BAND_PCT, REACH_TIMEOUT_S, HOLD_S, LAND_TIMEOUT_S = 2.0, 60.0, 5.0, 120.0
CRITERIA = {"time_to_reach_s": 20.0, "overshoot_pct": 5.0, "hold_rms_m": 0.2, "est_alt_rms_m": 0.2,
            "touchdown_speed_mps": 1.0}  # fmt: skip


def fly(mass_kg: float = 2.5, ku_n: float = 30.0, drag_nspm: float = 0.5, gust_n: float = 0.0, gust_at_s: float = 8.0,
        baro_noise_m: float = 0.1, imu: ImuConfig | None = DEFAULT_IMU, params: dict | None = None, seed: int = 1,
        fail: tuple[int, int, float] | None = None, alt_m: float = 10.0) -> dict:  # fmt: skip
    """One flight; its figures (``vtol-gcs analyze``'s names), ``passed`` against :data:`CRITERIA`."""
    faults = SensorFaults(gust_n=gust_n, gust_at_s=gust_at_s, gust_for_s=3.0)
    loop = ClosedLoop(ParamSet(params or {}), PlantParams(mass_kg=mass_kg, thrust_coeff_n=ku_n, drag_nspm=drag_nspm),
                      BaroConfig(noise_std_m=baro_noise_m), seed=seed, disturbance=faults.disturbance(),
                      imu=imu)  # fmt: skip
    loop.arm_and_takeoff(alt_m)
    takeoff_k = loop.k
    end = loop.k + round(REACH_TIMEOUT_S / loop.dt_s)
    failed_at_k = None if fail is None else round(fail[2] / loop.dt_s)
    while loop.k < end:
        if loop.k == failed_at_k and loop.imu is not None and fail is not None:
            loop.imu.inject(fail[0], fail[1], loop.k)
        loop.tick()
        if abs(loop.plant.alt_m - alt_m) <= BAND_PCT / 100 * alt_m and failed_at_k is None:
            end = min(end, loop.k + round(HOLD_S / loop.dt_s))
        if failed_at_k is not None and not loop.core.armed:
            break
    step_end_k = loop.k if failed_at_k is None else min(failed_at_k, loop.k)
    if loop.core.armed and loop.core.mode.name != "LAND":
        loop.core.land()
    end = loop.k + round(LAND_TIMEOUT_S / loop.dt_s)
    while loop.k < end and loop.core.armed:
        loop.tick()
    tr = loop.trace.arrays()
    rec = FlightRecord(dt_s=loop.dt_s, target_m=alt_m, band_pct=BAND_PCT, takeoff_k=takeoff_k, step_end_k=step_end_k,
                       n=loop.k, landed_disarmed=not loop.core.armed and loop.plant.alt_m <= 1e-3,
                       ku_model=loop.core.model.thrust_coeff_n, thrust_limit_n=loop.core.model.thrust_max_n,
                       alt=tr["alt"], climb=tr["climb"], est_alt=tr["est_alt"], est_climb=tr["est_climb"],
                       u=tr["u"])  # fmt: skip
    m = flight_metrics(rec, landing=True)
    m["passed"] = bool(rec.landed_disarmed) and all(m.get(k) is not None and m[k] <= v for k, v in CRITERIA.items())
    m["imu"] = loop.core.status().imu._asdict()
    m["max_descent_mps"] = float(-np.min(tr["climb"]))
    m["lowest_before_land_m"] = float(np.min(tr["alt"][step_end_k : step_end_k + round(3.0 / loop.dt_s)]))
    return m


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="The demo's flight in process with the IMU, on a mismatched vehicle.")
    ap.add_argument("--mass", type=float, default=2.5)
    ap.add_argument("--ku", type=float, default=30.0)
    ap.add_argument("--drag", type=float, default=0.5)
    ap.add_argument("--gust", type=float, default=0.0, help="a 3 s gust at 8 s, N (up)")
    ap.add_argument("--no-imu", action="store_true", help="predict from the thrust model")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    imu = None if args.no_imu else ImuConfig()
    print(json.dumps(fly(args.mass, args.ku, args.drag, args.gust, imu=imu, seed=args.seed), indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
