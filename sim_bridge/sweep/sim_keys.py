"""The ``sim.NAME`` keys of a sweep: every option of ``vtol-sim``, read from its own parser, so an option added to
the sim is a sweep key with no second list to keep.

``sim.NAME`` is ``vtol-sim --NAME`` (``sim.baro_drift_mps`` is ``--baro-drift-mps``): a flag (``--no-gps``)
takes 0 or 1, an integer option a whole number, an option that is off unless given (``--gps-fail-at``) a time.
Left out are the options that say how a process runs rather than what it flies (:data:`RUN_OPTIONS`): the sweep
sets those itself (the seed is the run's). A run's values go through :meth:`SimConfig.from_args` as the sim's
own options do, so the sim's checks refuse what the sim would refuse, in the sim's words.

A sweep flies the barometer alone unless told otherwise (what the lean loop models, and what the sweeps before
these keys flew): every ``--no-SENSOR`` flag is 1 in a sweep (:data:`SENSOR_OFF`); ``sim.no_gps = 0`` fits the
GPS receiver and flies the full in-process loop.
"""

from __future__ import annotations

import argparse
import difflib
import functools
import math
from dataclasses import dataclass

from sim_bridge.sim.cli import build_parser
from sim_bridge.sim.config import SimConfig

RUN_OPTIONS = frozenset(
    {"help", "instance", "host", "port", "speed", "realtime", "spin_us", "seed", "duration", "truth_csv"}
)
SENSOR_OFF = "no_"  # a flag named --no-SENSOR removes a sensor: a sweep's default is without it


@dataclass(frozen=True)
class SimOption:
    """One ``vtol-sim`` option as a sweep key; ``kind``: flag, int, float, optional (a float, off unless given) or
    text."""

    name: str
    flag: str  # "--baro-drift-mps"
    kind: str
    default: object  # vtol-sim's
    sweep_default: object  # a sweep's (the sensors off)

    def value(self, x: float) -> object:
        """``x`` (a spec's number) as the option's value; ValueError naming the key when it cannot be one."""
        if self.kind == "text":
            raise ValueError(f"sim.{self.name} ({self.flag}) takes text: a sweep varies numbers")
        if not math.isfinite(x):
            raise ValueError(f"sim.{self.name}: {x!r} is not a finite number")
        if self.kind == "flag":
            if x not in (0.0, 1.0):
                raise ValueError(f"sim.{self.name} is the flag {self.flag}: 0 or 1, got {x:g}")
            return bool(x)
        if self.kind == "int":
            if x != int(x):
                raise ValueError(f"sim.{self.name} ({self.flag}) takes a whole number, got {x:g}")
            return int(x)
        return float(x)


def _kind(action: argparse.Action) -> str:
    if action.nargs == 0 and action.const is True:  # store_true
        return "flag"
    if action.type is int:
        return "int"
    if action.type is float:
        return "optional" if action.default is None else "float"
    return "text"


@functools.cache
def options() -> dict[str, SimOption]:
    """Every sweep key's option by name (``mass``, ``baro_drift_mps``...), in ``vtol-sim --help`` order."""
    out = {}
    for action in build_parser()._actions:  # argparse lists its options nowhere public
        if action.dest in RUN_OPTIONS or not action.option_strings:
            continue
        kind = _kind(action)
        off = kind == "flag" and action.dest.startswith(SENSOR_OFF)
        out[action.dest] = SimOption(
            action.dest, action.option_strings[-1], kind, action.default, off or action.default
        )
    return out


def keys() -> list[str]:
    return [f"sim.{name}" for name in options()]


def nearest(key: str, valid: list[str]) -> str:
    """The valid keys nearest to ``key`` (for a refusal's one line), or a few of them when none is near."""
    close = difflib.get_close_matches(key, valid, n=3, cutoff=0.6)
    return ", ".join(close) if close else ", ".join(valid[:6]) + ", ..."


@functools.cache
def _base() -> argparse.Namespace:
    ns = build_parser().parse_args([])
    for o in options().values():
        setattr(ns, o.name, o.sweep_default)
    return ns


def namespace(values: dict[str, float]) -> argparse.Namespace:
    """``vtol-sim``'s parsed options of a run: the sweep's defaults, then ``values`` (by name, without ``sim.``)."""
    ns = argparse.Namespace(**vars(_base()))
    table = options()
    for name, x in values.items():
        setattr(ns, name, table[name].value(x))
    return ns


def config(values: dict[str, float] | None = None) -> SimConfig:
    """The simulated vehicle of a run, as ``vtol-sim`` builds it from the same options (ConfigError as the sim's)."""
    return SimConfig.from_args(namespace(values or {}))


@functools.cache
def base_config() -> SimConfig:
    """A sweep's vehicle when no ``sim.*`` key is given: ``vtol-sim``'s defaults with the barometer alone."""
    return config()


def argv(values: dict[str, float], skip: frozenset[str] = frozenset()) -> list[str]:
    """``vtol-sim`` options giving a run's vehicle: each whose value is not the sim's default (``skip``: options the
    caller passes itself)."""
    ns, out = namespace(values), []
    for o in options().values():
        v = getattr(ns, o.name)
        if o.name in skip or v == o.default:
            continue
        out += [o.flag] if o.kind == "flag" else [o.flag, repr(v)]
    return out
