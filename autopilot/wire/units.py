"""Unit and frame conversions between the core (SI, altitude positive up) and MAVLink's integers and NED.

The only module that knows MAVLink's mm, cm, cdeg, 1e7-degree and NED conventions (DESIGN.md section 7).
"""

from __future__ import annotations

import math

INT32_MAX = 2**31 - 1


def _clamp_int(x: float, lo: int, hi: int) -> int:
    if not math.isfinite(x):
        return 0
    return int(min(max(round(x), lo), hi))


def m_to_mm(alt_m: float) -> int:
    return _clamp_int(alt_m * 1000.0, -INT32_MAX, INT32_MAX)


def mps_to_cms_i16(v_mps: float) -> int:
    return _clamp_int(v_mps * 100.0, -32767, 32767)


def up_to_ned_z(alt_m: float) -> float:
    """NED z is down: z = −altitude."""
    return -alt_m


def ned_z_to_up(z_m: float) -> float:
    return -z_m


def deg_to_e7(deg: float) -> int:
    return _clamp_int(deg * 1e7, -INT32_MAX, INT32_MAX)


def e7_to_deg(v: int) -> float:
    return v / 1e7


def s_to_ms_u32(t_s: float) -> int:
    return _clamp_int(t_s * 1000.0, 0, 2**32 - 1)


def s_to_us(t_s: float) -> int:
    return _clamp_int(t_s * 1e6, 0, 2**63 - 1)


def motor_to_pwm(u: float, u_max: float) -> int:
    """Motor command 0 … u_max as a 1000–2000 µs servo output."""
    if not (math.isfinite(u) and u_max > 0.0):
        return 1000
    return _clamp_int(1000.0 + 1000.0 * min(max(u / u_max, 0.0), 1.0), 1000, 2000)
