"""Seeded closed-loop flights whose every tick is hashed: the proof that a structural change keeps behaviour.

Each scenario flies :class:`~sim_bridge.batch.closed_loop.ClosedLoop` with a script of commands on sim time and
hashes, tick by tick, everything the core gives out: the outputs record (every field, nested records included, as
exact float bits), the events it queues, the mission items it reports reached, each command's result, and the
plant's true altitude and climb. Only the core's public API is used (``step``, the commands, ``drain_events``,
``drain_reached``), so the flight core's insides can be rebuilt and held to the same digests.

``python -m tests.closed_loop.golden`` prints the digests; ``--record`` writes them to ``golden_flights.json``
(after an intended change of behaviour, said so in the commit).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import struct
import sys
from collections.abc import Callable
from dataclasses import dataclass, field, fields, is_dataclass
from enum import Enum
from pathlib import Path

from autopilot.core.flight import FlightCore
from autopilot.core.mission import Cmd, Frame, Mission, MissionItem
from autopilot.core.params import ParamSet
from sim_bridge.batch.closed_loop import ClosedLoop
from sim_bridge.plant.battery import BatteryConfig
from sim_bridge.plant.gps import GpsConfig
from sim_bridge.plant.rangefinder import RangefinderConfig
from sim_bridge.plant.wind import WindConfig

GOLDEN = Path(__file__).with_name("golden_flights.json")
REL = Frame.GLOBAL_RELATIVE_ALT_INT
Action = Callable[[FlightCore, ClosedLoop], object]
# Fields added to a record after the digests were recorded: hashed only when not at their default, so a flight in
# which a new feature does not act hashes as before (issue 22: the IMU's health in the status record).
ADDED_FIELDS = {("CoreStatus", "imu")}


def canon(value: object, out: list[bytes]) -> None:
    """Append an exact, order-preserving encoding of ``value`` (records by field, floats by their bits)."""
    if value is None:
        out.append(b"N")
    elif isinstance(value, bool):
        out.append(b"T" if value else b"F")
    elif isinstance(value, Enum):
        out.append(b"E" + str(int(value.value)).encode())  # type: ignore[call-overload]
    elif isinstance(value, int):
        out.append(b"I" + str(value).encode())
    elif isinstance(value, float):
        out.append(b"D" + struct.pack("<d", value))
    elif isinstance(value, str):
        out.append(b"S" + value.encode() + b"\0")
    elif hasattr(value, "_fields"):  # a NamedTuple: by field name, so a field's position may move
        defaults = value._field_defaults  # type: ignore[attr-defined]
        for name in sorted(value._fields):  # type: ignore[attr-defined]
            if (type(value).__name__, name) in ADDED_FIELDS and getattr(value, name) == defaults.get(name, ...):
                continue
            out.append(name.encode())
            canon(getattr(value, name), out)
    elif is_dataclass(value):
        for f in sorted(fields(value), key=lambda f: f.name):
            out.append(f.name.encode())
            canon(getattr(value, f.name), out)
    elif isinstance(value, tuple | list):
        out.append(b"L" + str(len(value)).encode())
        for v in value:
            canon(v, out)
    else:
        raise TypeError(f"cannot hash {type(value).__name__}")


@dataclass
class Scenario:
    name: str
    duration_s: float
    script: list[tuple[float, Action]]
    params: dict[str, float] = field(default_factory=dict)
    seed: int = 7
    sensors: dict[str, object] = field(default_factory=dict)
    baro_fail: tuple[float, float] | None = None  # sim seconds [from, to) without barometer samples


def fly(sc: Scenario) -> str:
    """The scenario's digest: every tick's outputs, events, reached items and command results, and the truth."""
    cl = ClosedLoop(ParamSet(sc.params), seed=sc.seed, **sc.sensors)  # type: ignore[arg-type]
    core = cl.core
    digest = hashlib.sha256()
    script = sorted(sc.script, key=lambda s: s[0])
    i = 0
    ticks = int(round(sc.duration_s / cl.dt_s))
    for k in range(ticks):
        t = k * cl.dt_s
        if sc.baro_fail is not None:
            cl.baro.failed = sc.baro_fail[0] <= t < sc.baro_fail[1]
        buf: list[bytes] = []
        while i < len(script) and script[i][0] <= t + 1e-9:
            canon(script[i][1](core, cl), buf)
            i += 1
        canon(cl.plant.alt_m, buf)
        canon(cl.plant.climb_mps, buf)
        canon(cl.tick(), buf)
        canon(core.drain_events(), buf)
        canon(core.drain_reached(), buf)
        digest.update(b"".join(buf))
    return digest.hexdigest()


def mission(*specs: tuple) -> Mission:
    items = [MissionItem(0, Frame.GLOBAL_INT, Cmd.NAV_WAYPOINT)]
    for n, (cmd, z, p1, p2) in enumerate(specs, start=1):
        items.append(MissionItem(n, REL, cmd, param1=p1, param2=p2, z=z))
    m, check = Mission.checked(items, 120.0)
    assert m is not None, check.reason
    return m


def _mission_plan() -> Mission:
    return mission(
        (Cmd.NAV_TAKEOFF, 8.0, 0.0, 0.0),
        (Cmd.DO_CHANGE_SPEED, 0.0, 2.0, 1.5),
        (Cmd.NAV_WAYPOINT, 12.0, 2.0, 0.0),
        (Cmd.CONDITION_DELAY, 0.0, 1.0, 0.0),
        (Cmd.NAV_LOITER_TIME, 6.0, 2.0, 0.0),
        (Cmd.DO_JUMP, 0.0, 3.0, 1.0),
        (Cmd.NAV_RETURN_TO_LAUNCH, 0.0, 0.0, 0.0),
    )


FUSED = {"gps": GpsConfig(), "rangefinder": RangefinderConfig(), "battery": BatteryConfig(),
         "wind": WindConfig(sigma_mps=0.5)}  # fmt: skip
FUSION_PARAMS = {"ALT_SRC_GPS": 1.0, "ALT_SRC_RNG": 1.0}


def _arm(core: FlightCore, cl: ClosedLoop) -> object:
    return core.arm()


def _takeoff(alt: float) -> Action:
    return lambda core, cl: core.takeoff(alt)


def _mode(mode: int) -> Action:
    return lambda core, cl: core.set_mode(mode)


def _alt(alt: float) -> Action:
    return lambda core, cl: core.set_target_alt(alt)


def _param(name: str, value: float) -> Action:
    return lambda core, cl: core.params.set(name, value)


BASIC = [(3.0, _arm), (3.5, _takeoff(10.0)), (25.0, _alt(6.0)), (35.0, lambda c, cl: c.land())]
MODES = [
    (3.0, _arm), (3.2, _takeoff(15.0)), (8.0, _mode(5)), (14.0, _mode(4)), (14.5, _alt(20.0)), (18.0, _mode(17)),
    (22.0, _mode(2)), (24.0, _mode(4)), (24.5, _alt(9.0)), (30.0, _mode(6)), (40.0, _mode(4)), (41.0, _mode(9)),
    (44.0, _mode(4)), (46.0, _param("ALT_KP", 0.6)), (48.0, _mode(6)), (49.0, _param("RTL_ALT", 1200.0)),
]  # fmt: skip
SCENARIOS = [
    Scenario("paper_loop", 50.0, BASIC, {"ALT_DOB_EN": 0.0}),
    Scenario("observer_on", 50.0, BASIC),
    Scenario("fused_sensors", 60.0, BASIC, FUSION_PARAMS, sensors=FUSED),
    Scenario("modes_rtl", 90.0, MODES, {"RTL_LOIT_TIME": 2000.0}),
    Scenario("modes_fused", 90.0, MODES, FUSION_PARAMS, seed=3, sensors=FUSED),
    Scenario(
        "mission",
        150.0,
        [
            (0.5, lambda c, cl: c.set_mission(_mission_plan())),
            (3.0, _arm),
            (3.1, _mode(3)),
            (3.2, _mode(4)),
            (3.3, lambda c, cl: c.mission_start(0, 0)),
            (40.0, _mode(5)),
            (43.0, _mode(3)),
            (60.0, lambda c, cl: c.set_mission_current(3)),
        ],
        {"RTL_LOIT_TIME": 1000.0},
    ),  # fmt: skip
    Scenario(
        "baro_loss",
        60.0,
        [(3.0, _arm), (3.5, _takeoff(10.0))],
        baro_fail=(20.0, 60.0),
    ),
    Scenario(
        "baro_loss_fused",
        60.0,
        [(3.0, _arm), (3.5, _takeoff(6.0)), (40.0, _mode(9))],
        FUSION_PARAMS,
        sensors=FUSED,
        baro_fail=(20.0, 30.0),
    ),
    Scenario(
        "gcs_and_battery",
        70.0,
        [
            (3.0, _arm),
            (3.5, _takeoff(10.0)),
            (15.0, lambda c, cl: c.gcs_lost(1)),
            (20.0, lambda c, cl: c.gcs_regained()),
            (21.0, _mode(4)),
            (21.5, _alt(12.0)),
            (30.0, _param("BATT_FS_LOW_ACT", 2.0)),
            (30.1, _param("BATT_LOW_MAH", 4990.0)),
        ],
        {"RTL_LOIT_TIME": 1000.0, "BATT_LOW_TIMER": 1.0},
        sensors={"battery": BatteryConfig(), "gps": GpsConfig()},
    ),  # fmt: skip
    Scenario(
        "refusals",
        20.0,
        [
            (0.1, _arm),
            (0.2, _takeoff(10.0)),
            (0.3, _mode(3)),
            (0.4, _mode(99)),
            (3.0, _mode(9)),
            (3.1, _arm),
            (3.2, _mode(4)),
            (3.3, _arm),
            (3.4, _takeoff(math.nan)),
            (3.5, _takeoff(500.0)),
            (3.6, lambda c, cl: c.rezero_baro()),
            (3.7, lambda c, cl: c.disarm()),
            (3.8, lambda c, cl: c.rezero_baro()),
            (6.0, _arm),
            (6.1, _takeoff(0.0)),
            (7.0, lambda c, cl: c.disarm()),
            (7.1, lambda c, cl: c.disarm(force=True)),
            (8.0, lambda c, cl: c.clear_mission()),
        ],
    ),  # fmt: skip
]


def digests() -> dict[str, str]:
    return {sc.name: fly(sc) for sc in SCENARIOS}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.closed_loop.golden", description=__doc__.split("\n\n")[0])
    ap.add_argument("--record", action="store_true", help=f"write the digests to {GOLDEN.name}")
    args = ap.parse_args(argv)
    d = digests()
    print(json.dumps(d, indent=1))
    if args.record:
        GOLDEN.write_text(json.dumps(d, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
