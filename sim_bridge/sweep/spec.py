"""A sweep's spec (TOML, read with :mod:`tomllib`), checked whole before anything runs, and run k's inputs.

    [sweep]     scenario, runs, repeat, seed, mode
    [scenario]  alt_m, hold_s, band_pct, timeout_s, step_s (> 0: a fixed schedule; needed by mode = "sitl")
                plan = "FILE.plan" (or .waypoints; relative to the spec): the plan a scenario = "mission" flies
    [vary]      "sim.NAME" / "param.NAME" / "inject.UNIT.TYPE" = { uniform = [lo, hi] } | { normal = [mean, std] }
                | { values = [...] } | { same_as = "sim.OTHER" } (the other input's value: e.g. an autopilot that
                knows the true mass)
    [fixed]     "sim.NAME" / "param.NAME" = value (the same for every run)
    [criteria]  METRIC = "<= 2" (also <, >=, >): a run passes when every criterion holds

``sim.NAME`` means what ``vtol-sim --NAME`` means (``sim.mass`` is ``--mass``, ``sim.baro_drift_mps``
``--baro-drift-mps``): every option of the sim, read from its parser (:mod:`.sim_keys`); ``param.NAME`` is a
parameter of the autopilot's table; ``inject.UNIT.TYPE`` is a time (s) at which MAV_CMD_INJECT_FAILURE's TYPE
(off, stuck, garbage, wrong, slow, delayed, intermittent, ok) reaches the sim's UNIT (baro, gps, rng, accel, gyro,
mag). A run flies the lean loop when it models every ``sim.*`` value of the spec, else the full in-process loop
(``Spec.full_loop``). Any mistake is a :class:`SpecError` with one line that says what and where (the CLI prints
it and exits 2). Run k's inputs and its noise seed come from (seed, k) alone, so a run's result does not depend on
the worker, the order or the cluster that flew it.
"""

from __future__ import annotations

import itertools
import math
import operator
import re
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from autopilot.core.errors import ConfigError
from autopilot.core.params import SPECS
from sim_bridge.batch.flight_metrics import LANDING_ONLY, METRICS, MISSION_ONLY
from sim_bridge.batch.lean import SCENARIOS, Scenario, flies_lean
from sim_bridge.batch.sim_loop import TYPES, UNITS, Injection
from sim_bridge.sim.config import SimConfig

from . import sim_keys

MODES = ("closed_loop", "sitl")
SWEEP_KEYS = {"scenario": str, "runs": int, "repeat": int, "seed": int, "mode": str}
SCENARIO_KEYS = ({f.name for f in fields(Scenario)} - {"kind", "mission"}) | {"plan"}
SIM_KEYS = tuple(sim_keys.options())
INJECT_KEYS = tuple(f"inject.{unit}.{kind}" for unit in UNITS for kind in TYPES)
DISTRIBUTIONS = ("uniform", "normal", "values", "same_as")
OPS = {"<=": operator.le, "<": operator.lt, ">=": operator.ge, ">": operator.gt}
CRITERION = re.compile(r"^\s*(<=|>=|<|>)\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*$")
SECTIONS = ("sweep", "scenario", "vary", "fixed", "criteria")
MAX_RUNS = 10_000_000


class SpecError(ConfigError):
    """A spec that cannot be flown: the message is one line naming the key."""


@dataclass(frozen=True)
class Vary:
    key: str  # "sim.mass", "param.ALT_KP"
    kind: str  # uniform | normal | values | same_as
    args: tuple  # numbers; for same_as the other key


@dataclass(frozen=True)
class Criterion:
    metric: str
    op: str
    limit: float

    def holds(self, value) -> bool:
        return (
            value is not None
            and not (isinstance(value, float) and math.isnan(value))
            and bool(OPS[self.op](float(value), self.limit))
        )

    def __str__(self) -> str:
        return f"{self.metric} {self.op} {self.limit:g}"


@dataclass(frozen=True)
class RunInputs:
    """Run k's inputs, as both flyers (the lean loop and the SITL pair) take them: ``values`` by key
    (``"sim.mass"``, ``"param.ALT_KP"``) as drawn, and the seed of the run's noise."""

    values: dict[str, float]
    noise_seed: int

    @property
    def sim(self) -> dict[str, float]:
        """The ``sim.*`` values by option name (``baro_drift_mps``)."""
        return {k[4:]: v for k, v in self.values.items() if k.startswith("sim.")}

    @property
    def truth(self) -> SimConfig:
        """The ``sim.*`` values as the simulated vehicle: the sim's own configuration of those options."""
        return sim_keys.config(self.sim)

    @property
    def injections(self) -> tuple[Injection, ...]:
        """The ``inject.*`` values: failures injected at their times."""
        return tuple(sorted(Injection(v, *k.split(".")[1:]) for k, v in self.values.items() if k.startswith("inject.")))

    @property
    def params(self) -> dict[str, float]:
        """The ``param.*`` values as autopilot parameters by name."""
        return {k[6:]: v for k, v in self.values.items() if k.startswith("param.")}


@dataclass(frozen=True)
class Spec:
    scenario: Scenario
    runs: int
    repeat: int = 1
    seed: int = 1
    mode: str = "closed_loop"
    full_loop: bool = False  # a sim.* value the lean loop does not model, or an injection: the full in-process loop
    vary: tuple[Vary, ...] = ()
    fixed: dict[str, float] = field(default_factory=dict)
    criteria: tuple[Criterion, ...] = ()

    @property
    def drawn(self) -> tuple[Vary, ...]:
        return tuple(v for v in self.vary if v.kind != "same_as")

    @property
    def grid(self) -> list[tuple[float, ...]] | None:
        """The grid's points when every drawn [vary] entry is a ``values`` list (flown ``repeat`` times), else None."""
        if not self.drawn or any(v.kind != "values" for v in self.drawn):
            return None
        return list(itertools.product(*(v.args for v in self.drawn)))

    @property
    def total_runs(self) -> int:
        grid = self.grid
        return len(grid) * self.repeat if grid is not None else self.runs

    @property
    def input_keys(self) -> list[str]:
        return [v.key for v in self.vary]

    def inputs(self, k: int) -> RunInputs:
        """Run ``k``'s input values and noise seed: from (seed, k) alone."""
        seq = np.random.SeedSequence([self.seed, k])
        noise_seed = int(seq.generate_state(1, np.uint32)[0])
        grid = self.grid
        values = dict(self.fixed)
        if grid is not None:
            values.update(zip((v.key for v in self.drawn), grid[k % len(grid)], strict=True))
        else:
            rng = np.random.default_rng(seq.spawn(1)[0])
            for v in self.drawn:
                if v.kind == "uniform":
                    values[v.key] = float(rng.uniform(v.args[0], v.args[1]))
                elif v.kind == "normal":
                    values[v.key] = float(rng.normal(v.args[0], v.args[1]))
                else:
                    values[v.key] = float(v.args[int(rng.integers(len(v.args)))])
        for v in self.vary:
            if v.kind == "same_as":
                values[v.key] = values[v.args[0]]
        return RunInputs(values, noise_seed)


def valid_keys() -> list[str]:
    return [f"sim.{k}" for k in SIM_KEYS] + [f"param.{k}" for k in SPECS] + list(INJECT_KEYS)


def _table(doc: dict, name: str) -> dict:
    t = doc.get(name, {})
    if not isinstance(t, dict):
        raise SpecError(f"[{name}] must be a table")
    return t


def _number(where: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise SpecError(f"{where}: {v!r} is not a finite number")
    return float(v)


def _check_key(where: str, key: str) -> None:
    if key not in valid_keys():
        raise SpecError(f"{where}: unknown key {key!r}; nearest valid keys: {sim_keys.nearest(key, valid_keys())}")


def _check_param_range(where: str, key: str, lo: float, hi: float) -> None:
    if key.startswith("param."):
        s = SPECS[key[6:]]
        if lo < s.min or hi > s.max:
            raise SpecError(
                f"{where}: {lo:g} … {hi:g} leaves {s.name}'s range [{s.min:g}, {s.max:g}] {s.unit}".rstrip()
            )


def _vary(key: str, entry) -> Vary:
    where = f"[vary] {key!r}"
    _check_key("[vary]", key)
    if not isinstance(entry, dict) or len(entry) != 1 or next(iter(entry)) not in DISTRIBUTIONS:
        raise SpecError(f"{where}: give exactly one of {', '.join(DISTRIBUTIONS)}, e.g. {{ uniform = [2.0, 3.0] }}")
    kind, raw = next(iter(entry.items()))
    if kind == "same_as":
        if not isinstance(raw, str):
            raise SpecError(f'{where}: same_as takes another key, e.g. {{ same_as = "sim.mass" }}')
        _check_key(where, raw)
        return Vary(key, kind, (raw,))
    if not isinstance(raw, list) or not raw:
        raise SpecError(f"{where}: {kind} takes a list of numbers")
    args = tuple(_number(where, x) for x in raw)
    if kind == "uniform":
        if len(args) != 2 or not args[0] <= args[1]:
            raise SpecError(f"{where}: uniform = [lo, hi] with lo <= hi, got {list(args)}")
        _check_param_range(where, key, *args)
    elif kind == "normal":
        if len(args) != 2 or not args[1] >= 0:
            raise SpecError(f"{where}: normal = [mean, std] with std >= 0, got {list(args)}")
    else:
        _check_param_range(where, key, min(args), max(args))
    return Vary(key, kind, args)


def _probes(vary: tuple[Vary, ...], fixed: dict[str, float]) -> dict[str, tuple[tuple[float, ...], int]]:
    """Values each key takes that show what it needs (a uniform's ends, a normal's mean and mean ± std, every
    value) and how many of them it must take (a normal's draws may leave the sim's range: those runs error)."""
    out: dict[str, tuple[tuple[float, ...], int]] = {k: ((x,), 1) for k, x in fixed.items()}
    for v in vary:
        if v.kind == "normal":
            out[v.key] = ((v.args[0], v.args[0] - v.args[1], v.args[0] + v.args[1]), 1)
        elif v.kind != "same_as":
            out[v.key] = (v.args, len(v.args))
    out.update({v.key: out[v.args[0]] for v in vary if v.kind == "same_as"})
    return out


def _full_loop(vary: tuple[Vary, ...], fixed: dict[str, float]) -> bool:
    """Whether the runs need the full in-process loop; the ``sim.*`` values checked as the sim checks them."""
    full = False
    for key, (xs, must) in _probes(vary, fixed).items():
        where = f"[{'fixed' if key in fixed else 'vary'}] {key!r}"
        if key.startswith("inject."):
            if min(xs[:must]) < 0:
                raise SpecError(f"{where}: a time >= 0 s, got {min(xs[:must]):g}")
            full = True
        elif key.startswith("sim."):
            for i, x in enumerate(xs):
                try:
                    full |= not flies_lean(sim_keys.config({key[4:]: x}))
                except ValueError as exc:  # ConfigError too: the sim's own refusal
                    if i < must:
                        raise SpecError(f"{where} = {x:g}: {exc}") from None
    return full


def _criterion(metric: str, text, scenario: str) -> Criterion:
    where = f"[criteria] {metric}"
    if metric not in METRICS:
        raise SpecError(f"{where}: unknown metric; valid metrics: {', '.join(METRICS)}")
    m = CRITERION.match(text) if isinstance(text, str) else None
    if m is None:
        raise SpecError(f'{where} = {text!r}: write it as "<= 2" (operators <=, <, >=, >)')
    op, limit = m.group(1), float(m.group(2))
    unit, lowest, highest = METRICS[metric]
    if metric in LANDING_ONLY and scenario not in ("land", "mission"):
        raise SpecError(f'{where}: a {scenario} flight never lands, so it has no {metric}; use scenario = "land"')
    if metric in MISSION_ONLY and scenario != "mission":
        raise SpecError(f'{where}: only a scenario = "mission" has {metric}')
    impossible = (op == "<=" and limit < lowest) or (op == "<" and limit <= lowest)
    impossible |= (op == ">=" and limit > highest) or (op == ">" and limit >= highest)
    if impossible:
        raise SpecError(f"{where} {op} {limit:g}: impossible, {metric} is never below {lowest:g} nor above {highest:g}")
    return Criterion(metric, op, limit)


def _plan(value, kind: str, base_dir: Path) -> tuple[tuple, float] | None:
    """``[scenario] plan``: the mission file of a mission scenario (relative to the spec's folder)."""
    if kind != "mission":
        if value is not None:
            raise SpecError(f'[scenario] plan: only a scenario = "mission" flies a plan (this one is {kind!r})')
        return None
    if not isinstance(value, str) or not value:
        raise SpecError('[scenario] plan: scenario = "mission" needs plan = "FILE.plan" (or a .waypoints file)')
    from .mission_plan import load_plan  # the ground station's file reader, only when a plan is asked for

    try:
        return load_plan(base_dir / value)
    except ValueError as exc:
        raise SpecError(f"[scenario] plan: {exc}") from None


def parse(doc: dict, base_dir: Path = Path(".")) -> Spec:
    """A :class:`Spec` from a TOML document's tables (files it names are relative to ``base_dir``); raises
    :class:`SpecError`."""
    for name in doc:
        if name not in SECTIONS:
            raise SpecError(f"unknown section [{name}]; valid sections: {', '.join(SECTIONS)}")
    sw = _table(doc, "sweep")
    for key, value in sw.items():
        if key not in SWEEP_KEYS:
            raise SpecError(f"[sweep] unknown key {key!r}; valid keys: {', '.join(SWEEP_KEYS)}")
        if not isinstance(value, SWEEP_KEYS[key]) or isinstance(value, bool):
            raise SpecError(
                f"[sweep] {key} = {value!r}: must be a{'n integer' if SWEEP_KEYS[key] is int else ' string'}"
            )
    kind = sw.get("scenario", "takeoff")
    if kind not in SCENARIOS:
        raise SpecError(f"[sweep] scenario = {kind!r}: use one of {', '.join(SCENARIOS)}")
    mode = sw.get("mode", "closed_loop")
    if mode not in MODES:
        raise SpecError(f"[sweep] mode = {mode!r}: use one of {', '.join(MODES)}")
    runs, repeat = sw.get("runs", 100), sw.get("repeat", 1)
    if not (1 <= runs <= MAX_RUNS) or not (1 <= repeat <= MAX_RUNS):
        raise SpecError(f"[sweep] runs = {runs}, repeat = {repeat}: each must be 1 … {MAX_RUNS}")
    sc = dict(_table(doc, "scenario"))
    for key in sc:
        if key not in SCENARIO_KEYS:
            raise SpecError(f"[scenario] unknown key {key!r}; valid keys: {', '.join(sorted(SCENARIO_KEYS))}")
    plan = _plan(sc.pop("plan", None), kind, base_dir)
    try:
        numbers = {k: _number(f"[scenario] {k}", v) for k, v in sc.items()}
        if plan is not None:
            numbers.setdefault("alt_m", plan[1])
        scenario = Scenario(kind, **numbers, mission=plan[0] if plan else ())
    except ValueError as exc:
        raise SpecError(f"[scenario] {exc}") from None
    if mode == "sitl" and not scenario.step_s > 0:
        raise SpecError(
            '[scenario] step_s: mode = "sitl" flies a fixed schedule (the autopilot\'s --script), give step_s > 0'
        )
    vary = tuple(_vary(k, v) for k, v in _table(doc, "vary").items())
    drawn = {v.key for v in vary if v.kind != "same_as"}
    for v in vary:
        if v.kind == "same_as" and v.args[0] not in drawn:
            raise SpecError(f"[vary] {v.key!r}: same_as {v.args[0]!r} names no drawn [vary] entry")
    fixed = {}
    for key, value in _table(doc, "fixed").items():
        _check_key("[fixed]", key)
        fixed[key] = _number(f"[fixed] {key}", value)
        _check_param_range(f"[fixed] {key!r}", key, fixed[key], fixed[key])
    both = set(fixed) & {v.key for v in vary}
    if both:
        raise SpecError(f"{sorted(both)[0]!r} is both in [vary] and in [fixed]")
    criteria = tuple(_criterion(k, v, kind) for k, v in _table(doc, "criteria").items())
    full_loop = _full_loop(vary, fixed)
    spec = Spec(scenario, runs, repeat, sw.get("seed", 1), mode, full_loop, vary, fixed, criteria)
    if spec.total_runs > MAX_RUNS:
        raise SpecError(f"the grid gives {spec.total_runs} runs, more than {MAX_RUNS}")
    return spec


def load(path: Path) -> Spec:
    try:
        doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise SpecError(f"{path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not TOML: {exc}") from None
    return parse(doc, Path(path).parent)
