"""The full in-process loop of a ``vtol-sim`` configuration: a :class:`~.closed_loop.ClosedLoop` built from a
:class:`~sim_bridge.sim.config.SimConfig`, for the sweeps' runs that vary what the lean loop does not model (GPS,
rangefinder, battery, wind, the barometer's drift, the IMU, the initial altitude, the sim's scheduled faults).

The sim's scheduled faults (``--baro-fail-at``, ``--baro-glitch-at``, ``--gps-fail-at``) are set on the sensors
at each tick from the same schedule the sim reads. Failures injected at a time (:class:`Injection`: what
MAV_CMD_INJECT_FAILURE does to the sim's sensors) go through the sim's own
:class:`~sim_bridge.plant.injection.SensorFailure` on the readings, drawing GARBAGE from the sim's injection stream,
and the IMU's through its own (:meth:`~sim_bridge.plant.imu.ImuModel.inject`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from autopilot.core.flight import CoreOutputs
from autopilot.core.params import ParamSet
from autopilot.wire.dialect import MAV
from sim_bridge.plant.baro import BaroConfig, BaroReading
from sim_bridge.plant.dynamics import PlantParams
from sim_bridge.plant.injection import TYPE_NAMES, SensorFailure, baro_failure, gps_failure, rng_failure
from sim_bridge.plant.streams import INJECT_STREAM
from sim_bridge.sim.config import SimConfig

from .closed_loop import ClosedLoop

# SimConfig's fields that say how a process runs, not what it flies; every other field is modelled here (a test
# holds the two lists to SimConfig's fields, so a field added to the sim is flown or fails that test).
RUN_FIELDS = ("host", "port", "speed", "realtime", "spin_us", "seed", "duration_s", "truth_csv")
MODELLED_FIELDS = (
    "rate_hz", "initial_alt_m", "baro_noise_m", "field_amsl_m", "mass_kg", "thrust_coeff_n", "drag_nspm", "faults",
    "gps", "battery", "baro_drift_mps", "baro_walk_m", "rangefinder", "wind", "imu",
)  # fmt: skip
IMU_UNITS = {"accel": MAV.FAILURE_UNIT_SENSOR_ACCEL, "gyro": MAV.FAILURE_UNIT_SENSOR_GYRO,
             "mag": MAV.FAILURE_UNIT_SENSOR_MAG}  # fmt: skip
# The sensors MAV_CMD_INJECT_FAILURE reaches in the sim, by their FAILURE_UNIT; TYPES are FAILURE_TYPE 0, 1...
UNIT_IDS = {"baro": MAV.FAILURE_UNIT_SENSOR_BARO, "gps": MAV.FAILURE_UNIT_SENSOR_GPS,
            "rng": MAV.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR, **IMU_UNITS}  # fmt: skip
UNITS = tuple(UNIT_IDS)
TYPES = tuple(name.lower() for name in TYPE_NAMES)


@dataclass(frozen=True, order=True)
class Injection:
    """At vehicle time ``at_s``, ``unit``'s failure becomes ``kind`` (a FAILURE_TYPE name: ok, off, stuck...)."""

    at_s: float
    unit: str
    kind: str

    def __post_init__(self) -> None:
        if self.unit not in UNITS or self.kind not in TYPES:
            raise ValueError(f"inject.{self.unit}.{self.kind}: units {', '.join(UNITS)}; types {', '.join(TYPES)}")

    @property
    def script_item(self) -> str:
        """The autopilot's ``--script`` item sending it as MAV_CMD_INJECT_FAILURE at its time."""
        return f"failure:{UNIT_IDS[self.unit]}:{TYPES.index(self.kind)}@{self.at_s!r}"


class SimLoop(ClosedLoop):
    """:class:`ClosedLoop` flying ``config`` (its sensors, faults and vehicle) with ``injections`` at their times."""

    def __init__(self, config: SimConfig, params: ParamSet, seed: int, injections: tuple[Injection, ...] = ()) -> None:
        baro = BaroConfig(noise_std_m=config.baro_noise_m, field_amsl_m=config.field_amsl_m,
                          drift_mps=config.baro_drift_mps, walk_m=config.baro_walk_m)  # fmt: skip
        plant = PlantParams(mass_kg=config.mass_kg, thrust_coeff_n=config.thrust_coeff_n, drag_nspm=config.drag_nspm)
        super().__init__(params, plant, baro, seed, config.rate_hz, config.faults.disturbance(), config.initial_alt_m,
                         gps=config.gps, battery=config.battery, rangefinder=config.rangefinder,
                         wind=config.wind, imu=config.imu)  # fmt: skip
        f = config.faults
        self._baro_faults = f.baro_at if f.baro_scheduled else None
        self._gps_faults = f.gps_at if f.gps_scheduled and self.gps is not None else None
        self._injections = sorted(injections, reverse=True)  # the next one last
        self._failures: dict[str, SensorFailure] = {}
        if injections:
            self._wrap_sensors(np.random.default_rng([INJECT_STREAM, seed]))

    def _wrap_sensors(self, g: np.random.Generator) -> None:
        """Each injected sensor's reading through its failure, as the sim puts it before the sim link."""
        dt, k = self.dt_s, lambda: self.k
        units = {i.unit for i in self._injections}
        if "baro" in units:
            fail = self._failures["baro"] = baro_failure(g, dt)

            def baro_through(r: BaroReading) -> BaroReading:
                p = fail.apply(r.press_hpa, k())
                return r._replace(press_hpa=math.nan if p is None else p)

            self.baro.through = baro_through
        if "gps" in units and self.gps is not None:
            self._failures["gps"] = gps_failure(g, dt)
            self.gps.read = _through(self.gps.read, self._failures["gps"], k, None)  # type: ignore[method-assign]
        if "rng" in units and self.rangefinder is not None:
            c = self.rangefinder.config
            self._failures["rng"] = rng_failure(g, dt, c.min_m, c.max_m)
            self.rangefinder.read = _through(self.rangefinder.read, self._failures["rng"], k, math.nan)  # type: ignore[method-assign]

    def tick(self) -> CoreOutputs:
        t = self.time_s
        if self._baro_faults is not None:
            self.baro.failed, self.baro.glitch_m = self._baro_faults(round(t * 1000.0) / 1000.0)
        if self._gps_faults is not None:
            assert self.gps is not None
            self.gps.failed, self.gps.silent = self._gps_faults(t)
        while self._injections and self._injections[-1].at_s <= t + 1e-9:
            i = self._injections.pop()
            failure = self._failures.get(i.unit)
            if failure is not None:
                failure.set(TYPES.index(i.kind), self.k)
            elif i.unit in IMU_UNITS and self.imu is not None:
                self.imu.inject(IMU_UNITS[i.unit], TYPES.index(i.kind), self.k)
        return super().tick()


def _through(read: Callable, failure: SensorFailure, k: Callable[[], int], none) -> Callable:
    """``read`` whose value goes through ``failure`` (``none`` when it publishes nothing)."""

    def failing(*args):
        v = read(*args)
        if v is None:
            return None
        out = failure.apply(v, k())
        return none if out is None else out

    return failing
