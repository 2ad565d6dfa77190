"""The instance plan and the shared numbers: ports, system ids, the rate rule, home.

Instance i uses sim port 4560+10·i, GCS ports 14550+10·i (QGroundControl, MAVProxy), 14540+i (MAVSDK,
PX4's convention) and TCP 5760+10·i, and sysid i+1; the sim is sysid 250. gcs_scripts keeps copies of the
ports (it talks MAVLink only and imports no autopilot); a test holds them equal. The formula is the
documentation, so no vehicle gets other ports: a swarm is planned by choosing instance numbers whose ports
meet no other's (:func:`plan`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from autopilot.core.errors import ConfigError

from . import units

BASE_SIM_PORT = 4560
BASE_QGC_PORT = 14550
BASE_MAVSDK_PORT = 14540
BASE_TCP_PORT = 5760
SIM_SYSID = 250  # the simulator's MAVLink system id

HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594
HOME_LAT_E7 = units.deg_to_e7(HOME_LAT_DEG)
HOME_LON_E7 = units.deg_to_e7(HOME_LON_DEG)


def ports(instance: int) -> dict[str, int]:
    """{"sim", "qgc", "mavsdk", "tcp"}: instance ``instance``'s ports."""
    off = 10 * instance
    return {
        "sim": BASE_SIM_PORT + off,
        "qgc": BASE_QGC_PORT + off,
        "mavsdk": BASE_MAVSDK_PORT + instance,
        "tcp": BASE_TCP_PORT + off,
    }


def sysid_for(instance: int) -> int:
    return instance + 1


MAX_INSTANCE = 99  # the largest --instance the autopilot takes


def _usable() -> frozenset[int]:
    """The instances 0..MAX_INSTANCE, from 0 up, whose ports meet none of a lower usable one's: any two of
    them can run side by side, in one ``vtol-sitl`` or in several. From the formula this leaves out 10, 20, ...,
    90: MAVSDK's 14540+10·k is the QGC port 14550+10·(k-1)."""
    held: set[int] = set()
    usable = []
    for i in range(MAX_INSTANCE + 1):
        mine = set(ports(i).values())
        if not mine & held:
            usable.append(i)
            held |= mine
    return frozenset(usable)


USABLE = _usable()


def instance_ok(instance: int) -> bool:
    return instance in USABLE


def slot(instance: int) -> int:
    """How many usable instances lie below ``instance``: a swarm's vehicles take consecutive slots across the
    numbers left out, so a rule on the slot (a core each in turn) spreads them evenly."""
    return sum(1 for i in USABLE if i < instance)


def plan(count: int, first: int = 0, free: Callable[[int], bool] = lambda i: True) -> list[int]:
    """The ``count`` usable instances from ``first`` up, passing by those ``free`` refuses (held by another
    run); their ports are pairwise disjoint. ConfigError, in the words ``vtol-sitl`` prints, when fewer fit."""
    if count < 1:
        raise ConfigError(f"-n {count}: start at least 1 vehicle")
    fit = sorted(i for i in USABLE if i >= first)
    if len(fit) < count:
        lower = ", or a lower --first-instance" if first > 0 else ""
        raise ConfigError(
            f"-n {count} from instance {first}: only {len(fit)} vehicles fit in instances {first}..{MAX_INSTANCE} "
            f"with ports of their own (10, 20, ... are left out: MAVSDK's 14540+i would be another vehicle's QGC "
            f"port); use -n {len(fit)} or fewer{lower}"
        )
    chosen: list[int] = []
    for i in fit:
        if free(i):
            chosen.append(i)
            if len(chosen) == count:
                return chosen
    raise ConfigError(
        f"-n {count} from instance {first}: only {len(chosen)} of the {len(fit)} usable instances from there are "
        "free (the others are held by running vehicles, test runs or benchmarks); stop some of them or use a smaller -n"
    )


def period_us(rate_hz: float) -> int:
    return int(round(1e6 / rate_hz))


def rate_ok(rate_hz: float) -> bool:
    """50-500 Hz with a period of a whole number of microseconds (e.g. 100, 250, 400: 2500 µs)."""
    if not (math.isfinite(rate_hz) and 50.0 <= rate_hz <= 500.0):
        return False
    p = 1e6 / rate_hz
    return abs(p - round(p)) <= 1e-6


def check_rate(rate_hz: float) -> float:
    """``rate_hz`` when :func:`rate_ok`, else ConfigError with the message both command lines print."""
    if not rate_ok(rate_hz):
        raise ConfigError(
            f"--rate-hz {rate_hz:g}: use 50-500 Hz with a whole-microsecond period (e.g. 50, 100, 200, 250, 400, 500)"
        )
    return rate_hz
