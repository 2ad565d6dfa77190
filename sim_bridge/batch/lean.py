"""The lean closed loop for sweeps: one seeded flight (take off, hold, optionally land) and only what its metrics need.

The same :class:`~autopilot.core.flight.FlightCore`, :class:`~sim_bridge.plant.dynamics.VerticalPlant` and ISA
barometer as ``vtol-sim`` + ``vtol-autopilot``, with the barometer's noise drawn from ``default_rng(seed)`` as the
sim draws it, so a lean flight and a SITL flight with the same seed see the same noise. Unlike
:class:`~sim_bridge.batch.closed_loop.ClosedLoop` it keeps no per-tick trace of a dozen series: five preallocated
lists (true altitude and climb, estimate, motor command) that :mod:`.flight_metrics` reads once at the end.
No GPS receiver and no battery: the altitude loop reads neither.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.core.flight import CoreInputs, FlightCore, Mode
from autopilot.core.hotpath import new_record
from autopilot.core.mission import ALT_CMDS, AMSL_FRAMES, HOLD_CMDS, Mission, MissionItem, MissionState
from autopilot.core.params import ParamSet
from sim_bridge.plant.baro import BaroConfig, isa_pressure_hpa, isa_temperature_c
from sim_bridge.plant.dynamics import PlantParams, VerticalPlant
from sim_bridge.plant.faults import SensorFaults

from .flight_metrics import FlightRecord, flight_metrics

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


@dataclass(frozen=True)
class SimTruth:
    """The simulated vehicle and its sensors, named as ``vtol-sim``'s options (``mass`` is ``--mass``...); the
    defaults are the plant's and the barometer's."""

    mass: float = PlantParams.mass_kg
    ku: float = PlantParams.thrust_coeff_n
    drag: float = PlantParams.drag_nspm
    baro_noise: float = BaroConfig.noise_std_m
    field_amsl: float = BaroConfig.field_amsl_m
    gust_n: float = 0.0
    gust_at: float = 0.0
    gust_for: float = 1e9
    rate_hz: float = 100.0

    def plant(self) -> VerticalPlant:
        faults = SensorFaults(gust_n=self.gust_n, gust_at_s=self.gust_at, gust_for_s=self.gust_for)
        params = PlantParams(mass_kg=self.mass, thrust_coeff_n=self.ku, drag_nspm=self.drag)
        # One RK4 step a tick (the sim takes 4): with the drag's time constant m/B of seconds the two agree to
        # within 1e-12 m, and the plant is a fifth of a lean tick's cost.
        return VerticalPlant(params, disturbance=faults.disturbance(), substeps=1)


@dataclass
class LeanFlight:
    """One flight: ``fly()`` returns its metrics (the names of ``vtol-gcs analyze``) and the 10 Hz altitude."""

    scenario: Scenario = field(default_factory=Scenario)
    truth: SimTruth = field(default_factory=SimTruth)
    params: dict[str, float] = field(default_factory=dict)
    seed: int = 1
    ticks: int = field(default=0, init=False)  # control periods the last fly() took

    def fly(self) -> tuple[dict, np.ndarray]:
        sc, truth = self.scenario, self.truth
        dt = 1.0 / truth.rate_hz
        core = FlightCore(ParamSet(self.params))
        plant = truth.plant()
        flight_s = (
            MISSION_TIMEOUT_S if sc.kind == "mission" else max(sc.timeout_s + sc.hold_s, sc.step_s) + LAND_TIMEOUT_S
        )
        n_max = int(math.ceil((PREARM_TIMEOUT_S + flight_s) / dt)) + 2
        rng = np.random.default_rng(self.seed)  # the sim's barometer stream: vtol-sim --seed
        noise = (rng.standard_normal(n_max) * truth.baro_noise).tolist() if truth.baro_noise > 0 else [0.0] * n_max
        field_m = truth.field_amsl
        temp_c = isa_temperature_c(field_m)
        zs, vs, ez, ev, us = ([0.0] * n_max for _ in range(5))
        step, pstep = core.step, plant.step
        k = 0

        def tick() -> float:
            """One control period (as ClosedLoop.tick); returns the true altitude after it."""
            nonlocal k
            z = plant.alt_m
            zs[k] = z
            vs[k] = plant.climb_mps
            out = step(
                new_record(CoreInputs, (k * dt, isa_pressure_hpa(field_m + z + noise[k]), temp_c, None, None, None)), dt
            )
            est = out.estimate
            ez[k] = est.alt_m
            ev[k] = est.climb_mps
            us[k] = u = out.u
            pstep(u, dt)
            k += 1
            return plant.alt_m

        def until(t_s: float) -> None:  # the first tick k with k·dt >= t_s (the script's rule)
            while k * dt < t_s - 1e-9:
                tick()

        fixed = sc.step_s > 0
        if fixed:
            until(ARM_AT_S)
        else:
            end = round(PREARM_TIMEOUT_S / dt)
            while k < end and core.prearm_failures():
                tick()
        rec = FlightRecord(dt_s=dt, target_m=sc.alt_m, band_pct=sc.band_pct, hold_from_reach=sc.kind == "hold")
        mission = None
        if sc.kind == "mission":
            mission, check = Mission.checked(sc.mission, core.params["ALT_MAX"])
            if mission is None:
                raise RuntimeError(f"mission refused: {check.reason}")
            core.set_mission(mission)
        start = core.mission_start if mission else (lambda: core.takeoff(sc.alt_m))
        for i, command in enumerate((core.arm, start)):
            if fixed and i:
                until(TAKEOFF_AT_S)
            result = command()
            if not result.ok:
                raise RuntimeError(f"{result.reason} at t = {k * dt:.2f} s")
        rec.takeoff_k = k
        extra: dict = {}
        if mission is not None:
            reached: list[tuple[int, int]] = []  # (seq, the tick it was reached)
            started: dict[int, int] = {}  # seq -> the tick it became current
            end, last = k + round(MISSION_TIMEOUT_S / dt), core.mission_status
            while k < end:
                tick()
                reached.extend((seq, k - 1) for seq in core.drain_reached())
                st = core.mission_status
                if st is not last:
                    started.setdefault(st.seq, k - 1)
                    last = st
                if st.state == MissionState.COMPLETE and (not core.armed or core.mode != Mode.AUTO):
                    break
            rec.step_end_k = started.get(2, k)
            rec.landed_disarmed = not core.armed and plant.alt_m <= 1e-3
            extra = _mission_figures(mission, reached, started, zs, dt, k - rec.takeoff_k, core.home_amsl_m)
        elif fixed:
            until(TAKEOFF_AT_S + sc.step_s)
        else:
            band_m = sc.band_pct / 100.0 * sc.alt_m
            target, hold_n = sc.alt_m, round(sc.hold_s / dt)
            end = k + round(sc.timeout_s / dt)
            while k < end:
                if abs(tick() - target) <= band_m:
                    end = k + hold_n
                    break
            while k < end:
                tick()
        if mission is None:
            rec.step_end_k = k
        if sc.kind == "land" and mission is None:
            result = core.land()
            if not result.ok:
                raise RuntimeError(f"land refused: {result.reason}")
            end = k + round(LAND_TIMEOUT_S / dt)
            while k < end and core.armed:
                tick()
            rec.landed_disarmed = not core.armed and plant.alt_m <= 1e-3
        rec.n = self.ticks = k
        every = max(1, round(ENVELOPE_EVERY_S / dt))
        alt = np.asarray(zs[:k])
        rec.alt, rec.climb, rec.est_alt, rec.est_climb = alt, np.asarray(vs[:k]), np.asarray(ez[:k]), np.asarray(ev[:k])
        rec.u = np.asarray(us[:k])
        rec.ku_model, rec.thrust_limit_n = core.model.thrust_coeff_n, core.model.thrust_max_n
        metrics = flight_metrics(rec, landing=sc.kind == "land" or bool(rec.landed_disarmed)) | extra
        return metrics, alt[rec.takeoff_k :: every].copy()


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
