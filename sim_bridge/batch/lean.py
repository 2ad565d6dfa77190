"""The lean closed loop for sweeps: one seeded flight (take off, hold, optionally land) and only what its metrics need.

The same :class:`~autopilot.core.flight.FlightCore`, :class:`~sim_bridge.plant.dynamics.VerticalPlant` and ISA
barometer as ``vtol-sim`` + ``vtol-autopilot``, with the barometer's noise drawn from ``default_rng(seed)`` as the
sim draws it, so a lean flight and a SITL flight with the same seed see the same noise. Unlike
:class:`~sim_bridge.batch.closed_loop.ClosedLoop` it keeps no per-tick trace of a dozen series: five preallocated
lists (true altitude and climb, estimate, motor command) that :mod:`.flight_metrics` reads once at the end.
It models the vehicle, the barometer's noise and the gust (:func:`flies_lean`); a flight of anything else a
``vtol-sim`` configuration holds (GPS, rangefinder, battery, wind, drift, IMU, faults, injections) flies the full
in-process loop (:class:`~.sim_loop.SimLoop`) behind the same interface and figures.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from autopilot.core.flight import CoreInputs, FlightCore, Mode
from autopilot.core.hotpath import new_record
from autopilot.core.mission import ALT_CMDS, AMSL_FRAMES, HOLD_CMDS, Mission, MissionItem, MissionState
from autopilot.core.params import ParamSet
from sim_bridge.plant.baro import isa_pressure_hpa, isa_temperature_c
from sim_bridge.plant.dynamics import PlantParams, VerticalPlant
from sim_bridge.sim.config import SimConfig
from sim_bridge.sweep import sim_keys

from .flight_metrics import FlightRecord, flight_metrics
from .sim_loop import Injection, SimLoop

SCENARIOS = ("takeoff", "hold", "land", "mission")
PREARM_TIMEOUT_S = 5.0
ARM_AT_S, TAKEOFF_AT_S = 2.0, 2.5  # the fixed schedule's commands (vehicle time)
LAND_TIMEOUT_S = 120.0
MISSION_TIMEOUT_S = 900.0  # vehicle time a mission may take, MISSION_START to its end
ENVELOPE_EVERY_S = 0.1  # the altitude kept for the envelope plot: one sample per 0.1 s of vehicle time


@dataclass(frozen=True)
class Scenario:
    """``kind``: takeoff (take off to ``alt_m``, hold ``hold_s`` after first reaching the band, stop), hold (the
    same, the hold figures over the whole hold rather than from settling) or land (the demo's flight: the
    takeoff and hold, then LAND until disarmed). ``band_pct``: the settling band, % of the step (analyze's
    ``--band``); ``timeout_s``: vehicle time allowed to reach the band. ``step_s`` > 0 flies a fixed schedule
    instead, as ``vtol-autopilot --script`` does (what ``mode = "sitl"`` flies): arm at ``ARM_AT_S``, take off at
    ``TAKEOFF_AT_S``, the step lasting ``step_s``; each command runs before the tick of its time, as the script's do."""

    kind: str = "takeoff"
    alt_m: float = 10.0
    hold_s: float = 5.0
    band_pct: float = 2.0
    timeout_s: float = 60.0
    step_s: float = 0.0
    mission: tuple[MissionItem, ...] = ()  # the plan of a mission scenario, home first (see sweep.mission_plan)

    def __post_init__(self) -> None:
        if self.kind not in SCENARIOS:
            raise ValueError(f"scenario {self.kind!r}: use one of {', '.join(SCENARIOS)}")
        if (self.kind == "mission") != bool(self.mission):
            raise ValueError("a mission scenario, and only one, flies a plan")
        for name in ("alt_m", "band_pct", "timeout_s"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"scenario.{name} must be a positive number, got {getattr(self, name)!r}")
        for name in ("hold_s", "step_s"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"scenario.{name} must be >= 0, got {getattr(self, name)!r}")


LEAN_FIELDS = ("rate_hz", "baro_noise_m", "field_amsl_m", "mass_kg", "thrust_coeff_n", "drag_nspm")
LEAN_FAULTS = ("gust_n", "gust_at_s", "gust_for_s")  # of SimConfig.faults


def flies_lean(config: SimConfig) -> bool:
    """Whether the lean loop models all of ``config``: the vehicle, the barometer's noise, the gust, nothing else
    (the sweep's defaults otherwise, :func:`~sim_bridge.sweep.sim_keys.config`)."""
    base = sim_keys.base_config()
    kept = {name: getattr(base, name) for name in LEAN_FIELDS}
    faults = dataclasses.replace(config.faults, **{name: getattr(base.faults, name) for name in LEAN_FAULTS})
    return dataclasses.replace(config, faults=faults, **kept) == base


def lean_plant(config: SimConfig) -> VerticalPlant:
    params = PlantParams(mass_kg=config.mass_kg, thrust_coeff_n=config.thrust_coeff_n, drag_nspm=config.drag_nspm)
    # One RK4 step a tick (the sim takes 4): the drag's time constant m/B is seconds, far longer than a tick,
    # so the two trajectories agree far below what the metrics resolve, and one step costs less.
    return VerticalPlant(params, disturbance=config.faults.disturbance(), substeps=1)


class _LeanLoop:
    """One lean flight's loop: the core, the plant, the five per-tick series and ``k``, the ticks flown."""

    def __init__(self, truth: SimConfig, core: FlightCore, n_max: int, seed: int) -> None:
        self.dt = 1.0 / truth.rate_hz
        self.core, self.plant = core, lean_plant(truth)
        rng = np.random.default_rng(seed)  # the sim's barometer stream: vtol-sim --seed
        sigma = truth.baro_noise_m
        noise = (rng.standard_normal(n_max) * sigma).tolist() if sigma > 0 else [0.0] * n_max
        self.zs, self.vs, self.ez, self.ev, self.us = ([0.0] * n_max for _ in range(5))
        self.k = 0
        self.tick = self._tick_function(noise, truth.field_amsl_m)

    def _tick_function(self, noise: list[float], field_m: float) -> Callable[[], float]:
        """``tick()``: one control period (as ClosedLoop.tick), returning the true altitude after it. A closure
        over locals: the sweep's hot path."""
        plant, step, pstep, dt = self.plant, self.core.step, self.plant.step, self.dt
        zs, vs, ez, ev, us = self.zs, self.vs, self.ez, self.ev, self.us
        temp_c = isa_temperature_c(field_m)

        def tick() -> float:
            k = self.k
            z = plant.alt_m
            zs[k] = z
            vs[k] = plant.climb_mps
            out = step(
                new_record(
                    CoreInputs, (k * dt, isa_pressure_hpa(field_m + z + noise[k]), temp_c, None, None, None, None)
                ),
                dt,
            )
            est = out.estimate
            ez[k] = est.alt_m
            ev[k] = est.climb_mps
            us[k] = u = out.u
            pstep(u, dt)
            self.k = k + 1
            return plant.alt_m

        return tick

    def until(self, t_s: float) -> None:
        """Tick up to the first tick k with k·dt >= t_s (the script's rule)."""
        while self.k * self.dt < t_s - 1e-9:
            self.tick()

    def ticks_for(self, duration_s: float) -> int:
        """The tick ``duration_s`` after this one."""
        return self.k + round(duration_s / self.dt)

    def landed_disarmed(self) -> bool:
        return not self.core.armed and self.plant.alt_m <= 1e-3

    def series(self, rec: FlightRecord) -> None:
        """Hand the flown ticks' series to ``rec``."""
        k = self.k
        rec.alt, rec.climb = np.asarray(self.zs[:k]), np.asarray(self.vs[:k])
        rec.est_alt, rec.est_climb, rec.u = np.asarray(self.ez[:k]), np.asarray(self.ev[:k]), np.asarray(self.us[:k])


class _SimLoopTicks(_LeanLoop):
    """The full in-process loop (:class:`~.sim_loop.SimLoop`) behind the lean loop's interface and series."""

    def __init__(self, loop: SimLoop, n_max: int) -> None:
        self.dt, self.core, self.plant = loop.dt_s, loop.core, loop.plant
        self.zs, self.vs, self.ez, self.ev, self.us = ([0.0] * n_max for _ in range(5))
        self.k = 0
        plant, step, zs, vs, ez, ev, us = self.plant, loop.tick, self.zs, self.vs, self.ez, self.ev, self.us

        def tick() -> float:
            k = self.k
            zs[k], vs[k] = plant.alt_m, plant.climb_mps
            out = step()
            ez[k], ev[k], us[k] = out.estimate.alt_m, out.estimate.climb_mps, out.u
            self.k = k + 1
            return plant.alt_m

        self.tick = tick


@dataclass
class LeanFlight:
    """One flight: ``fly()`` returns its metrics (the names of ``vtol-gcs analyze``) and the 10 Hz altitude."""

    scenario: Scenario = field(default_factory=Scenario)
    truth: SimConfig = field(default_factory=sim_keys.base_config)
    params: dict[str, float] = field(default_factory=dict)
    seed: int = 1
    full: bool = False  # fly the full loop even where the lean loop models ``truth`` (one loop for a whole sweep)
    injections: tuple[Injection, ...] = ()
    ticks: int = field(default=0, init=False)  # control periods the last fly() took

    def fly(self) -> tuple[dict, np.ndarray]:
        sc = self.scenario
        loop = self._loop()
        self._wait_until_ready(loop)
        rec = FlightRecord(dt_s=loop.dt, target_m=sc.alt_m, band_pct=sc.band_pct, hold_from_reach=sc.kind == "hold")
        mission = self._take_off(loop)
        rec.takeoff_k = loop.k
        extra: dict = {}
        if mission is not None:
            extra = self._fly_mission(loop, mission, rec)
        else:
            self._fly_step(loop)
            rec.step_end_k = loop.k
            if sc.kind == "land":
                self._land(loop, rec)
        rec.n = self.ticks = loop.k
        loop.series(rec)
        rec.ku_model, rec.thrust_limit_n = loop.core.model.thrust_coeff_n, loop.core.model.thrust_max_n
        metrics = flight_metrics(rec, landing=sc.kind == "land" or bool(rec.landed_disarmed)) | extra
        every = max(1, round(ENVELOPE_EVERY_S / loop.dt))
        return metrics, rec.alt[rec.takeoff_k :: every].copy()

    def _loop(self) -> _LeanLoop:
        """The lean loop where it models the flight, else the full in-process one."""
        params = ParamSet(self.params)
        if not self.full and not self.injections and flies_lean(self.truth):
            return _LeanLoop(self.truth, FlightCore(params), self._max_ticks(), self.seed)
        return _SimLoopTicks(SimLoop(self.truth, params, self.seed, self.injections), self._max_ticks())

    def _max_ticks(self) -> int:
        """Ticks the longest flight of the scenario may take (the lists are preallocated)."""
        sc, dt = self.scenario, 1.0 / self.truth.rate_hz
        flight_s = (
            MISSION_TIMEOUT_S if sc.kind == "mission" else max(sc.timeout_s + sc.hold_s, sc.step_s) + LAND_TIMEOUT_S
        )
        return int(math.ceil((PREARM_TIMEOUT_S + flight_s) / dt)) + 2

    def _wait_until_ready(self, loop: _LeanLoop) -> None:
        """The fixed schedule's arming time, or until the pre-arm checks pass (``PREARM_TIMEOUT_S`` at most)."""
        if self.scenario.step_s > 0:
            loop.until(ARM_AT_S)
            return
        end = round(PREARM_TIMEOUT_S / loop.dt)
        while loop.k < end and loop.core.prearm_failures():
            loop.tick()

    def _take_off(self, loop: _LeanLoop) -> Mission | None:
        """Arm, then take off or start the scenario's mission (returned); a refusal raises."""
        sc, core = self.scenario, loop.core
        mission = None
        if sc.kind == "mission":
            mission, check = Mission.checked(sc.mission, core.params["ALT_MAX"])
            if mission is None:
                raise RuntimeError(f"mission refused: {check.reason}")
            core.set_mission(mission)
        start = core.mission_start if mission else (lambda: core.takeoff(sc.alt_m))
        for i, command in enumerate((core.arm, start)):
            if sc.step_s > 0 and i:
                loop.until(TAKEOFF_AT_S)
            result = command()
            if not result.ok:
                raise RuntimeError(f"{result.reason} at t = {loop.k * loop.dt:.2f} s")
        return mission

    def _fly_mission(self, loop: _LeanLoop, mission: Mission, rec: FlightRecord) -> dict:
        """Fly the mission to its end (or ``MISSION_TIMEOUT_S``); the mission-only figures."""
        core = loop.core
        reached: list[tuple[int, int]] = []  # (seq, the tick it was reached)
        started: dict[int, int] = {}  # seq -> the tick it became current
        end, last = loop.ticks_for(MISSION_TIMEOUT_S), core.mission_status
        while loop.k < end:
            loop.tick()
            reached.extend((seq, loop.k - 1) for seq in core.drain_reached())
            st = core.mission_status
            if st is not last:
                started.setdefault(st.seq, loop.k - 1)
                last = st
            if st.state == MissionState.COMPLETE and (not core.armed or core.mode != Mode.AUTO):
                break
        rec.step_end_k = started.get(2, loop.k)
        rec.landed_disarmed = loop.landed_disarmed()
        return _mission_figures(mission, reached, started, loop.zs, loop.dt, loop.k - rec.takeoff_k, core.home_amsl_m)

    def _fly_step(self, loop: _LeanLoop) -> None:
        """The step: the fixed schedule's ``step_s``, or until the band is reached then ``hold_s`` more."""
        sc = self.scenario
        if sc.step_s > 0:
            loop.until(TAKEOFF_AT_S + sc.step_s)
            return
        band_m = sc.band_pct / 100.0 * sc.alt_m
        end = loop.ticks_for(sc.timeout_s)
        while loop.k < end:
            if abs(loop.tick() - sc.alt_m) <= band_m:
                end = loop.ticks_for(sc.hold_s)
                break
        while loop.k < end:
            loop.tick()

    def _land(self, loop: _LeanLoop, rec: FlightRecord) -> None:
        """LAND until disarmed (``LAND_TIMEOUT_S`` at most)."""
        result = loop.core.land()
        if not result.ok:
            raise RuntimeError(f"land refused: {result.reason}")
        end = loop.ticks_for(LAND_TIMEOUT_S)
        while loop.k < end and loop.core.armed:
            loop.tick()
        rec.landed_disarmed = loop.landed_disarmed()


def _mission_figures(mission, reached, started, zs, dt, ticks, home_amsl_m) -> dict:
    """The mission-only figures (:data:`~.flight_metrics.MISSION_ONLY`) from the reached and started ticks."""
    items = mission.items
    errs, holds = [], []
    for seq, k in reached:
        it = items[seq]
        if it.command in ALT_CMDS and it.z != 0.0:
            alt = it.z - home_amsl_m if it.frame in AMSL_FRAMES else it.z
            errs.append(abs(zs[k] - alt))
        nxt = started.get(seq + 1)
        if it.command in HOLD_CMDS and it.param1 > 0 and nxt is not None and nxt >= k:
            holds.append(abs((nxt - k) * dt - it.param1))
    return {
        "mission_time_s": ticks * dt,
        "items_reached": float(len({seq for seq, _ in reached})),
        "reached_err_max_m": max(errs) if errs else None,
        "hold_err_max_s": max(holds) if holds else None,
    }
