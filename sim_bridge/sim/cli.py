"""``vtol-sim``: the plant-simulator process's command line (options, start-up line, exit summary).

The process itself is :class:`~sim_bridge.sim.process.Sim`, configured by a
:class:`~sim_bridge.sim.config.SimConfig`. Exit codes: 0 after a run, 2 for a bad option or a port that
cannot be bound. The last line, ``vtol-sim: summary {json}``, is what ``vtol-bench`` reads.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import signal
import sys
import time

from autopilot.core.errors import ConfigError
from autopilot.wire.heap import freeze_startup
from sim_bridge.plant.battery import BatteryConfig
from sim_bridge.plant.gps import GpsConfig
from sim_bridge.plant.imu import ImuConfig
from sim_bridge.plant.rangefinder import RangefinderConfig
from sim_bridge.plant.wind import WindConfig

from .config import SimConfig, imu_option
from .process import Sim

# The sensors' defaults, read from instances (a compiled dataclass's class holds no field values).
Bat, Gps, Rng, Wind = BatteryConfig(), GpsConfig(), RangefinderConfig(), WindConfig()


def _add_vehicle_options(ap: argparse.ArgumentParser) -> None:
    """--mass, --ku, --drag: the simulated vehicle, its defaults the plant's (paper Table 1)."""
    cfg = SimConfig
    ap.add_argument("--mass", type=float, default=cfg.mass_kg, help=f"true vehicle mass, kg (default {cfg.mass_kg:g})")
    ap.add_argument(
        "--ku",
        type=float,
        default=cfg.thrust_coeff_n,
        help=f"true thrust coefficient k_u, N (T = k_u u^2; default {cfg.thrust_coeff_n:g})",
    )
    ap.add_argument(
        "--drag",
        type=float,
        default=cfg.drag_nspm,
        help=f"true linear drag coefficient B, N.s/m (default {cfg.drag_nspm:g})",
    )


def _add_imu_options(ap: argparse.ArgumentParser) -> None:
    """--no-imu and one --imu-* option per field of the IMU's configuration, its help and default the field's."""
    imu = ap.add_argument_group("IMU (HIL_SENSOR every tick: accelerometer, gyro, magnetometer of a level airframe)")
    imu.add_argument("--no-imu", action="store_true", help="no IMU")
    for f in dataclasses.fields(ImuConfig):
        imu.add_argument(
            imu_option(f.name), type=float, default=f.default, help=f"{f.metadata['help']} (default {f.default:g})"
        )


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="vtol-sim", description="vtol-sitl plant simulator (vertical dynamics + barometer)."
    )
    ap.add_argument("-I", "--instance", type=int, default=0, help="instance i: port 4560+10*i (default 0)")
    ap.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=None, help="bind port (default 4560+10*i)")
    ap.add_argument(
        "--rate-hz", type=float, default=100.0, help="sensor/control rate, whole-µs period, 50-500 Hz (default 100)"
    )
    ap.add_argument(
        "--speed",
        type=float,
        default=0.0,
        help="lockstep pacing: sim seconds per wall second; 0 = as fast as possible (default)",
    )
    ap.add_argument("--realtime", action="store_true", help="integrate on the wall clock instead of lockstep")
    ap.add_argument(
        "--spin-us",
        type=int,
        default=0,
        metavar="US",
        help="lockstep: busy-wait up to US µs for each reply before sleeping (needs its own core; default 0)",
    )
    ap.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    ap.add_argument("--duration", type=float, default=None, help="stop after this much sim time, s")
    ap.add_argument("--initial-alt", type=float, default=0.0, help="initial altitude above ground, m (default 0)")
    ap.add_argument("--baro-noise", type=float, default=0.1, help="baro noise std, m (default 0.1)")
    ap.add_argument("--field-amsl", type=float, default=0.0, help="ground height above sea level, m (default 0)")
    _add_vehicle_options(ap)
    ap.add_argument(
        "--gust-n",
        type=float,
        default=0.0,
        help="disturbance force, N (positive up), applied from --gust-at for --gust-for",
    )
    ap.add_argument("--gust-at", type=float, default=0.0, help="disturbance start, sim s")
    ap.add_argument("--gust-for", type=float, default=1e9, help="disturbance duration, s")
    ap.add_argument("--truth-csv", default=None, help="write the true trajectory (float64) to this CSV")
    ap.add_argument(
        "--baro-fail-at", type=float, default=None, help="fault: the barometer gives no reading from this sim time, s"
    )
    ap.add_argument("--baro-fail-for", type=float, default=1e9, help="fault: ... for this long, s (default: for ever)")
    ap.add_argument(
        "--baro-glitch-at",
        type=float,
        default=None,
        help="fault: add --baro-glitch-m to the baro from this sim time, s",
    )
    ap.add_argument("--baro-glitch-m", type=float, default=20.0, help="fault: glitch size, m (default 20)")
    ap.add_argument("--baro-glitch-for", type=float, default=1.0, help="fault: glitch duration, s (default 1)")
    ap.add_argument("--baro-drift-mps", type=float, default=0.0, help="baro drift rate, m/s of pressure altitude")
    ap.add_argument("--baro-walk-m", type=float, default=0.0, help="baro drift random walk, sigma after 100 s, m")
    wind = ap.add_argument_group("vertical wind (Dryden-style turbulence through the drag)")
    wind.add_argument("--wind-sigma-mps", type=float, default=0.0, help="turbulence intensity, m/s (default 0: none)")
    wind.add_argument("--wind-length-m", type=float, default=Wind.length_m, help="its length scale, m (default 20)")
    wind.add_argument("--wind-mean-mps", type=float, default=Wind.mean_mps, help="mean wind carrying it, m/s (5)")
    rng = ap.add_argument_group("downward rangefinder (DISTANCE_SENSOR at 20 Hz, flat ground)")
    rng.add_argument("--no-rng", action="store_true", help="no rangefinder")
    rng.add_argument("--rng-max-m", type=float, default=Rng.max_m, help="maximum range, m (default 8)")
    rng.add_argument("--rng-min-m", type=float, default=Rng.min_m, help="minimum range, m (default 0.05)")
    rng.add_argument("--rng-noise-m", type=float, default=Rng.noise_m, help="distance noise sigma, m (default 0.02)")
    gps = ap.add_argument_group("GPS receiver (HIL_GPS at 5 Hz, fix at home)")
    gps.add_argument("--no-gps", action="store_true", help="no GPS receiver")
    gps.add_argument("--gps-noise-m", type=float, default=Gps.noise_m, help="altitude error sigma, m (default 1.5)")
    gps.add_argument("--gps-tau-s", type=float, default=Gps.tau_s, help="its correlation time, s (default 30)")
    gps.add_argument("--gps-delay-ms", type=float, default=Gps.delay_ms, help="latency of a fix, ms (default 0)")
    gps.add_argument("--gps-fail-at", type=float, default=None, help="fault: the fix is lost from this sim time, s")
    gps.add_argument("--gps-fail-for", type=float, default=1e9, help="fault: ... for this long, s (default: for ever)")
    gps.add_argument(
        "--gps-fail-silent", action="store_true", help="fault: the receiver stops sending (default: it reports NO_FIX)"
    )
    _add_imu_options(ap)
    bat = ap.add_argument_group("battery (BATTERY_STATUS at 10 Hz; current from the thrust's power)")
    bat.add_argument("--no-battery", action="store_true", help="no battery monitor")
    bat.add_argument("--battery-mah", type=float, default=Bat.capacity_mah, help="capacity, mAh (default 5000)")
    bat.add_argument("--battery-cells", type=int, default=Bat.cells, help="LiPo cells in series (default 4)")
    bat.add_argument("--battery-r-cell-ohm", type=float, default=Bat.r_cell_ohm, help="resistance per cell (0.006)")
    bat.add_argument(
        "--rotor-area-m2", type=float, default=Bat.rotor_area_m2, help="disk area of the 4 rotors, m^2 (12-inch: 0.292)"
    )
    bat.add_argument("--power-efficiency", type=float, default=Bat.efficiency, help="rotors, motors, ESCs (0.55)")
    bat.add_argument("--avionics-w", type=float, default=Bat.avionics_w, help="constant draw, W (default 5)")
    return ap


def _mode_text(config: SimConfig) -> str:
    if config.realtime:
        return "realtime"
    return f"lockstep speed {config.speed:g}" if config.speed else "lockstep as fast as possible"


def _budget_us(sim: Sim, served_s: float | None) -> dict[str, float]:
    n = max(sim.k, 1)
    out = {name: total / n * 1e6 for name, total in sim.budget_s.items()}
    if served_s:
        out["wait"] = max(0.0, served_s / n * 1e6 - sum(out.values()))
    return out


def _print_summary(sim: Sim, wall0: float, end: float) -> None:
    """The exit lines: one for people, one ``vtol-sim: summary {json}`` for vtol-bench."""
    wall = end - wall0
    t = sim.time_us / 1e6
    print(
        f"vtol-sim: stopped at t = {t:.2f} s after {wall:.2f} s wall "
        f"({t / wall if wall > 0 else 0:.1f} sim s per wall s "
        f"incl. waiting for the autopilot), resends {sim.resends}, stale replies {sim.stale}",
        flush=True,
    )
    ru = resource.getrusage(resource.RUSAGE_SELF)
    served = end - sim.first_frame_wall if sim.first_frame_wall is not None else None
    # One machine-readable line for vtol-bench: wall time from the first frame served to the end.
    summary = {
        "sim_s": t,
        "ticks": sim.k,
        "wall_s": wall,
        "served_wall_s": served,
        "resends": sim.resends,
        "stale": sim.stale,
        "mailbox_frames": sim.link.box_frames,  # frames that went through shared memory (autopilot.wire.shm)
        "cpu_s": ru.ru_utime + ru.ru_stime,
        # µs per tick in each part of the sim's lockstep tick; "wait" is the rest of the served time (the autopilot
        # and the link's latency, and pacing)
        "budget_us": _budget_us(sim, served),
    }
    print("vtol-sim: summary " + json.dumps(summary), flush=True)


def main(argv: list[str] | None = None) -> int:
    try:
        config = SimConfig.from_args(build_parser().parse_args(argv))
    except ConfigError as exc:
        print(f"vtol-sim: {exc}", file=sys.stderr)
        return 2
    try:
        sim = Sim(config)
    except OSError as exc:
        print(
            f"vtol-sim: cannot bind {config.host}:{config.port}: {exc.strerror} (another sim running? use --instance)",
            file=sys.stderr,
        )
        return 2

    def stop(*_a):
        sim.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print(
        f"vtol-sim: {config.host}:{config.port}, {_mode_text(config)}, {config.rate_hz:g} Hz, seed {config.seed}",
        flush=True,
    )
    wall0 = time.monotonic()
    freeze_startup()
    try:
        sim.run_realtime() if config.realtime else sim.run_lockstep()
    finally:
        sim.close()
    _print_summary(sim, wall0, time.monotonic())
    return 0
