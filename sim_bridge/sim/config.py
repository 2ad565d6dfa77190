"""The sim's configuration: a frozen, typed record built from ``vtol-sim``'s options, checked on creation.

Its error messages name the command-line options, since that is where every value comes from; ``vtol-sim``
prints them as they are.
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass, field, fields

from autopilot.core.errors import ConfigError
from autopilot.wire.instance import BASE_SIM_PORT, check_rate, ports
from sim_bridge.plant.battery import BatteryConfig
from sim_bridge.plant.dynamics import PlantParams
from sim_bridge.plant.faults import SensorFaults
from sim_bridge.plant.gps import GpsConfig
from sim_bridge.plant.imu import ImuConfig
from sim_bridge.plant.rangefinder import RangefinderConfig
from sim_bridge.plant.wind import WindConfig

_PLANT = PlantParams()  # an instance: a compiled dataclass's class holds no field values


@dataclass(frozen=True)
class SimConfig:
    """Where the sim listens, how it runs, the simulated vehicle and its faults (units in the names)."""

    host: str = "127.0.0.1"
    port: int = BASE_SIM_PORT
    rate_hz: float = 100.0
    speed: float = 0.0  # lockstep pacing: sim seconds per wall second; 0 = as fast as possible
    realtime: bool = False
    spin_us: int = 0
    seed: int = 1
    duration_s: float | None = None
    initial_alt_m: float = 0.0
    baro_noise_m: float = 0.1
    field_amsl_m: float = 0.0
    mass_kg: float = _PLANT.mass_kg  # the simulated vehicle's defaults are the plant's
    thrust_coeff_n: float = _PLANT.thrust_coeff_n
    drag_nspm: float = _PLANT.drag_nspm
    truth_csv: str | None = None
    faults: SensorFaults = field(default_factory=SensorFaults)
    gps: GpsConfig | None = field(default_factory=GpsConfig)  # None: no receiver
    battery: BatteryConfig | None = field(default_factory=BatteryConfig)  # None: no battery monitor
    baro_drift_mps: float = 0.0
    baro_walk_m: float = 0.0
    rangefinder: RangefinderConfig | None = field(default_factory=RangefinderConfig)  # None: no rangefinder
    wind: WindConfig | None = None  # None: no turbulence (the gust pulse is in ``faults``)
    imu: ImuConfig | None = field(default_factory=ImuConfig)  # None: no IMU (no HIL_SENSOR in the frame)

    def __post_init__(self) -> None:
        err = self._check()
        if err:
            raise ConfigError(err)

    def _check(self) -> str | None:
        try:
            check_rate(self.rate_hz)
        except ConfigError as exc:
            return str(exc)
        if not 0 <= self.spin_us <= 100_000:
            return f"--spin-us {self.spin_us}: use 0 (off) to 100000"
        if not (math.isfinite(self.speed) and self.speed >= 0):
            return f"--speed {self.speed}: use 0 (as fast as possible) or a positive factor"
        if not (math.isfinite(self.initial_alt_m) and self.initial_alt_m >= 0):
            return f"--initial-alt {self.initial_alt_m}: must be >= 0"
        if not (math.isfinite(self.baro_noise_m) and self.baro_noise_m >= 0):
            return f"--baro-noise {self.baro_noise_m}: must be >= 0"
        if not math.isfinite(self.baro_drift_mps):
            return f"--baro-drift-mps {self.baro_drift_mps}: must be finite"
        if not (math.isfinite(self.baro_walk_m) and self.baro_walk_m >= 0):
            return f"--baro-walk-m {self.baro_walk_m}: must be >= 0"
        if not (math.isfinite(self.mass_kg) and self.mass_kg > 0):
            return f"--mass {self.mass_kg}: must be > 0"
        if not (math.isfinite(self.thrust_coeff_n) and self.thrust_coeff_n > 0):
            return f"--ku {self.thrust_coeff_n}: must be > 0"
        if not (math.isfinite(self.drag_nspm) and self.drag_nspm >= 0):
            return f"--drag {self.drag_nspm}: must be >= 0"
        if self.duration_s is not None and not self.duration_s > 0:
            return f"--duration {self.duration_s}: must be > 0"
        f = self.faults
        if f.gps_fail_at_s is not None and not (math.isfinite(f.gps_fail_at_s) and f.gps_fail_for_s > 0):
            return (
                f"--gps-fail-at {f.gps_fail_at_s} --gps-fail-for {f.gps_fail_for_s}: a finite time and a duration > 0"
            )
        return None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> SimConfig:
        """From ``vtol-sim``'s parsed options; the port defaults to 4560+10·instance. Raises ConfigError."""
        return cls(
            host=args.host,
            port=ports(args.instance)["sim"] if args.port is None else args.port,
            rate_hz=args.rate_hz,
            speed=args.speed,
            realtime=args.realtime,
            spin_us=args.spin_us,
            seed=args.seed,
            duration_s=args.duration,
            initial_alt_m=args.initial_alt,
            baro_noise_m=args.baro_noise,
            field_amsl_m=args.field_amsl,
            mass_kg=args.mass,
            thrust_coeff_n=args.ku,
            drag_nspm=args.drag,
            truth_csv=args.truth_csv,
            faults=SensorFaults(
                baro_fail_at_s=args.baro_fail_at,
                baro_fail_for_s=args.baro_fail_for,
                baro_glitch_at_s=args.baro_glitch_at,
                baro_glitch_m=args.baro_glitch_m,
                baro_glitch_for_s=args.baro_glitch_for,
                gust_n=args.gust_n,
                gust_at_s=args.gust_at,
                gust_for_s=args.gust_for,
                gps_fail_at_s=args.gps_fail_at,
                gps_fail_for_s=args.gps_fail_for,
                gps_fail_silent=args.gps_fail_silent,
            ),
            gps=_built("--gps-noise-m / --gps-tau-s", GpsConfig, args.gps_noise_m, args.gps_tau_s,
                       delay_ms=_checked_delay_ms(args.gps_delay_ms), when=not args.no_gps),
            baro_drift_mps=args.baro_drift_mps,
            baro_walk_m=args.baro_walk_m,
            rangefinder=_built("--rng-*", RangefinderConfig, max_m=args.rng_max_m, min_m=args.rng_min_m,
                               noise_m=args.rng_noise_m, when=not args.no_rng),
            wind=_built("--wind-*", WindConfig, sigma_mps=args.wind_sigma_mps, length_m=args.wind_length_m,
                        mean_mps=args.wind_mean_mps, when=bool(args.wind_sigma_mps)),
            battery=_built("--battery-*", BatteryConfig, capacity_mah=args.battery_mah, cells=args.battery_cells,
                           r_cell_ohm=args.battery_r_cell_ohm, rotor_area_m2=args.rotor_area_m2,
                           efficiency=args.power_efficiency, avionics_w=args.avionics_w, when=not args.no_battery),
            imu=None if args.no_imu else imu_config(args),
        )  # fmt: skip


def _checked_delay_ms(delay_ms: float) -> float:
    if not (math.isfinite(delay_ms) and 0.0 <= delay_ms <= 1000.0):
        raise ConfigError(f"--gps-delay-ms {delay_ms:g}: use 0 to 1000")
    return delay_ms


def _built(options: str, cls, *args, when: bool = True, **kw):
    """``cls(*args, **kw)`` (None unless ``when``), its ValueError as a ConfigError naming the options."""
    if not when:
        return None
    try:
        return cls(*args, **kw)
    except ValueError as exc:
        raise ConfigError(f"{options}: {exc}") from None


def imu_option(name: str) -> str:
    """The ``vtol-sim`` option of :class:`~sim_bridge.plant.imu.ImuConfig`'s field ``name``: ``--imu-`` and the
    field's name (units in it), dashed."""
    return "--imu-" + name.replace("_", "-")


def imu_config(args: argparse.Namespace) -> ImuConfig:
    """The IMU from its ``--imu-*`` options (one per field); a bad value is a ConfigError naming its option."""
    values = {f.name: getattr(args, "imu_" + f.name) for f in fields(ImuConfig)}
    try:
        return ImuConfig(**values)
    except ValueError as exc:
        named = re.search(r"ImuConfig\.(\w+)", str(exc))
        name = named.group(1) if named else next(iter(values))
        raise ConfigError(f"{imu_option(name)} {values[name]:g}: {str(exc).split(' ', 1)[1]}") from None
