"""The instance plan and the shared numbers: ports, system ids, the rate rule, home.

Instance i uses sim port 4560+10·i, GCS ports 14550+10·i (QGroundControl, MAVProxy), 14540+i (MAVSDK,
PX4's convention) and TCP 5760+10·i, and sysid i+1; the sim is sysid 250. gcs_scripts keeps copies of the
ports (it talks MAVLink only and imports no autopilot); a test holds them equal.
"""

from __future__ import annotations

import math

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


def instance_ok(instance: int) -> bool:
    """MAVSDK's 14540+i meets a QGC port 14550+10·j only when i is a non-zero multiple of 10."""
    return 0 <= instance <= 99 and (instance < 10 or instance % 10 != 0)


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
