"""In-process closed loop: plant + barometer + the autopilot's flight core on one sim clock.

The same :class:`~autopilot.core.flight.FlightCore` the MAVLink shell runs, without sockets, for batch
experiments (``vtol-paper``) and closed-loop tests. Deterministic for a given seed. A GPS receiver and a battery
are optional (off by default, so the paper's runs are what they were); when on they report as the sim does
(GPS 5 Hz, battery 10 Hz), the GPS from a generator of its own. So are a downward rangefinder (20 Hz), the vertical
wind, the barometer's drift and an IMU (every tick, ``CoreInputs.imu``; off by default here, unlike the sim, so the
golden flights and the paper stay as they are), each from a generator of its own as in the sim: a seeded baro-only
flight is the same with or without them being possible.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from autopilot.core.flight import CoreInputs, CoreOutputs, FlightCore
from autopilot.core.hotpath import new_record
from autopilot.core.params import ParamSet
from autopilot.core.records import BatteryReading, GpsFix, ImuSample, RangeReading
from sim_bridge.plant.baro import BaroConfig, Barometer
from sim_bridge.plant.battery import Battery, BatteryConfig
from sim_bridge.plant.dynamics import PlantParams, VerticalPlant
from sim_bridge.plant.gps import DelayLine, GpsConfig, GpsReceiver
from sim_bridge.plant.imu import ImuConfig, ImuModel
from sim_bridge.plant.rangefinder import Rangefinder, RangefinderConfig
from sim_bridge.plant.streams import BARO_DRIFT_STREAM, GPS_STREAM, RNG_STREAM, WIND_STREAM
from sim_bridge.plant.wind import DrydenWind, WindConfig, disturbance_with_wind

GPS_EVERY_S, BATTERY_EVERY_S = 0.2, 0.1


class CoreView:
    """A flight core seen through a stand-in, for code that replaces one of its methods (a test's spy, the bench's
    timer): a compiled core's methods cannot be replaced on it, since a compiled class has no instance ``__dict__``.
    Set ``view.step = ...`` and hand the view (``loop.core = view``) to the code under test; everything not replaced
    is the core's own."""

    def __init__(self, core: FlightCore) -> None:
        self.core = core

    def __getattr__(self, name: str) -> Any:
        return getattr(self.core, name)


@dataclass
class Trace:
    """Per-tick arrays of one run (time, truth, estimate, reference, command)."""

    t: list = field(default_factory=list)
    alt: list = field(default_factory=list)
    climb: list = field(default_factory=list)
    est_alt: list = field(default_factory=list)
    est_climb: list = field(default_factory=list)
    ref_alt: list = field(default_factory=list)
    ref_climb: list = field(default_factory=list)
    baro_alt: list = field(default_factory=list)
    u: list = field(default_factory=list)
    thrust: list = field(default_factory=list)
    saturated: list = field(default_factory=list)
    state: list = field(default_factory=list)
    baro_drift: list = field(default_factory=list)  # the barometer's true drift (m)
    est_bias: list = field(default_factory=list)  # the filter's baro bias (m; NaN without fusion)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=float) for k, v in self.__dict__.items()}


class ClosedLoop:
    """Runs the flight core against the plant at ``rate_hz``; ``run_until`` advances sim time."""

    def __init__(
        self,
        params: ParamSet | None = None,
        plant_params: PlantParams | None = None,
        baro: BaroConfig | None = None,
        seed: int = 1,
        rate_hz: float = 100.0,
        disturbance: Callable[[float], float] | None = None,
        initial_alt_m: float = 0.0,
        gps: GpsConfig | None = None,
        battery: BatteryConfig | None = None,
        rangefinder: RangefinderConfig | None = None,
        wind: WindConfig | None = None,
        imu: ImuConfig | None = None,
    ) -> None:
        self.dt_s = 1.0 / rate_hz
        self.rng = np.random.default_rng(seed)
        self.wind = DrydenWind(np.random.default_rng([WIND_STREAM, seed]), wind, self.dt_s) if wind else None
        if self.wind is not None:
            drag = (plant_params or PlantParams()).drag_nspm
            disturbance = disturbance_with_wind(disturbance, self.wind, drag)
        self.plant = VerticalPlant(plant_params, alt_m=initial_alt_m, disturbance=disturbance)
        self.imu = ImuModel(imu, seed, self.dt_s, self.plant.p.gravity_mps2) if imu else None
        self.baro = Barometer(self.rng, baro or BaroConfig(), np.random.default_rng([BARO_DRIFT_STREAM, seed]))
        self.core = FlightCore(params)
        self.gps = GpsReceiver(np.random.default_rng([GPS_STREAM, seed]), gps) if gps else None
        self._gps_delay = DelayLine()
        self._gps_delay_k = round((gps.delay_ms if gps else 0.0) / 1000.0 * rate_hz)
        self.rangefinder = Rangefinder(np.random.default_rng([RNG_STREAM, seed]), rangefinder) if rangefinder else None
        self._rng_every = max(1, round(rate_hz / rangefinder.rate_hz)) if rangefinder else 0
        self.battery = Battery(battery) if battery else None
        self._gps_every = max(1, round(GPS_EVERY_S * rate_hz))
        self._bat_every = max(1, round(BATTERY_EVERY_S * rate_hz))
        self.trace = Trace()
        self.k = 0
        self.last: CoreOutputs | None = None

    @property
    def time_s(self) -> float:
        return self.k * self.dt_s

    def tick(self) -> CoreOutputs:
        """One control period: sense at t_k, compute, apply u over [t_k, t_k+1]."""
        t = self.time_s
        reading = self.baro.read(self.plant.alt_m, self.dt_s)
        gps = bat = rng = None
        if self.gps is not None:
            gps = self._gps_report(t)
        if self.rangefinder is not None and self.k % self._rng_every == 0:
            c = self.rangefinder.config
            rng = RangeReading(self.rangefinder.read(self.plant.alt_m), c.min_m, c.max_m)
        if self.battery is not None and self.k % self._bat_every == 0:
            b = self.battery.read()
            bat = BatteryReading(b.voltage_v, b.current_a, b.consumed_mah, self.battery.config.cells)
        imu = None
        if self.imu is not None:
            self.imu.motors_on = self.plant.u > 0.0  # vibration while the motors turn, as in the sim
            imu = new_record(ImuSample, (t, *self.imu.read(self.plant.mean_accel_mps2, self.k)))
        out = self.core.step(CoreInputs(t, reading.press_hpa, reading.temp_c, gps, bat, rng, imu), self.dt_s)
        tr = self.trace
        tr.t.append(t)
        tr.alt.append(self.plant.alt_m)
        tr.climb.append(self.plant.climb_mps)
        tr.est_alt.append(out.estimate.alt_m)
        tr.est_climb.append(out.estimate.climb_mps)
        tr.ref_alt.append(out.setpoint.alt_m)
        tr.ref_climb.append(out.setpoint.climb_mps)
        tr.baro_alt.append(out.baro_alt_m)
        tr.u.append(out.u)
        tr.thrust.append(out.thrust_n)
        tr.saturated.append(0 if out.terms is None else out.terms.saturation)
        tr.state.append(int(out.state))
        tr.baro_drift.append(self.baro.drift_m)
        tr.est_bias.append(out.fusion.bias_m if out.fusion is not None else math.nan)
        if self.wind is not None:
            self.wind.step()
        self.plant.step(out.u, self.dt_s)
        if self.battery is not None:
            self.battery.step(self.plant.p.thrust_coeff_n * self.plant.u**2, self.dt_s)
        self.k += 1
        self.last = out
        return out

    def _gps_report(self, t: float) -> GpsFix | None:
        """The fix reported this tick: measured now, or ``delay_ms`` ago (the receiver's latency)."""
        assert self.gps is not None
        if self.k % self._gps_every == 0:
            fix = self.gps.read(self.plant.alt_m, self._gps_every * self.dt_s)
            if fix is not None:
                self._gps_delay.push(self.k + self._gps_delay_k, fix)
        if self.k < self._gps_delay.due_k:
            return None
        fix = self._gps_delay.pop()
        return GpsFix(t, fix.fix_type, fix.lat_e7, fix.lon_e7, fix.alt_mm / 1000.0, fix.eph, fix.epv, fix.satellites)

    def run_for(self, duration_s: float) -> None:
        for _ in range(int(round(duration_s / self.dt_s))):
            self.tick()

    def run_until(self, predicate: Callable[[CoreOutputs], bool], timeout_s: float) -> bool:
        """Tick until ``predicate(outputs)`` holds or ``timeout_s`` of sim time passes."""
        end = self.time_s + timeout_s
        while self.time_s < end:
            if predicate(self.tick()):
                return True
        return False

    def arm_and_takeoff(self, alt_m: float, timeout_s: float = 5.0) -> None:
        """Wait for the pre-arm checks, arm, command the takeoff (raises RuntimeError on refusal)."""
        if not self.run_until(lambda o: not self.core.prearm_failures(), timeout_s):
            raise RuntimeError(f"pre-arm checks still failing: {self.core.prearm_failures()}")
        for result in (self.core.arm(), self.core.takeoff(alt_m)):
            if not result.ok:
                raise RuntimeError(result.reason)
