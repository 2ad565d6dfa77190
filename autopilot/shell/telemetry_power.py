"""Telemetry of the GPS receiver and the battery: GPS_RAW_INT, BATTERY_STATUS, and their part of SYS_STATUS.

Each function takes the core's outputs (:class:`~autopilot.core.records.CoreOutputs`: the last GPS and battery
reports and the status record) and gives encode arguments in pymavlink's order, for :class:`.telemetry.Builder`.
Unknown values are what MAVLink common.xml says to send: UINT16_MAX for eph/epv/vel/cog and cell voltages, -1 for
current, consumed charge and remaining percentage.

SYS_STATUS bits, as ArduPilot sets them (GCS_MAVLINK::update_sensor_status_flags): the GPS is present and enabled
while its receiver reports (a receiver silent past the GPS timeout is gone, as AP_GPS drops it to NO_GPS) and
healthy with a 3D fix; the battery is present and enabled once it has reported and healthy until its failsafe.
MAVSDK's ``health.is_global_position_ok`` is SYS_STATUS' GPS bit present and healthy (MAVSDK telemetry_impl.cpp,
``process_sys_status``), for every autopilot type.
"""

from __future__ import annotations

import math

from autopilot.core.records import CoreOutputs, Failsafe
from autopilot.wire import units
from autopilot.wire.dialect import MAV

U16_UNKNOWN = 65535
I16_UNKNOWN = 32767  # BATTERY_STATUS.temperature unknown
MAX_CELLS = 10  # BATTERY_STATUS.voltages
GPS_BIT = MAV.MAV_SYS_STATUS_SENSOR_GPS
BATTERY_BIT = MAV.MAV_SYS_STATUS_SENSOR_BATTERY


def sensor_bits(out: CoreOutputs) -> tuple[int, int]:
    """(present and enabled, healthy): the GPS and battery bits of SYS_STATUS."""
    status = out.status
    present = healthy = 0
    if status.gps_fix_type >= MAV.GPS_FIX_TYPE_NO_FIX:
        present |= GPS_BIT
        if status.gps_healthy:
            healthy |= GPS_BIT
    if out.battery is not None:
        present |= BATTERY_BIT
        if not status.failsafes & Failsafe.BATTERY:
            healthy |= BATTERY_BIT
    return present, healthy


def sys_status_battery(out: CoreOutputs) -> tuple[int, int, int]:
    """SYS_STATUS' (voltage_battery mV, current_battery cA, battery_remaining %)."""
    b = out.battery
    if b is None:
        return U16_UNKNOWN, -1, -1
    r = b.reading
    return _mv(r.voltage_v), _ca(r.current_a), _pct(b.remaining_pct)


def gps_raw_int(time_s: float, out: CoreOutputs) -> tuple:
    """GPS_RAW_INT from the last report; NO_FIX (nothing known) before the first one and after the GPS timeout."""
    fix = out.gps
    t_us = units.s_to_us(time_s)
    if fix is None or out.status.gps_fix_type == 0:
        return (t_us, MAV.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, U16_UNKNOWN, U16_UNKNOWN, U16_UNKNOWN, U16_UNKNOWN, 0) + (
            0,
        ) * 6
    # Ground speed and course are not reported by the receiver (UINT16_MAX); no ellipsoid height or accuracies.
    alt_mm = units.m_to_mm(fix.alt_amsl_m) if fix.fix_type >= MAV.GPS_FIX_TYPE_3D_FIX else 0
    return (
        t_us,
        fix.fix_type,
        fix.lat_e7,
        fix.lon_e7,
        alt_mm,
        fix.eph,
        fix.epv,
        U16_UNKNOWN,
        U16_UNKNOWN,
        min(fix.satellites, 255),
    ) + (0,) * 6


def battery_status(out: CoreOutputs) -> tuple:
    """BATTERY_STATUS (id 0, all flight systems, LiPo): cell voltages, current, consumed mAh, remaining % of
    BATT_CAPACITY, time remaining at the present current, charge state LOW once the failsafe is on."""
    b = out.battery
    function, kind = MAV.MAV_BATTERY_FUNCTION_ALL, MAV.MAV_BATTERY_TYPE_LIPO
    if b is None:
        cells = [U16_UNKNOWN] * MAX_CELLS
        return (0, function, kind, I16_UNKNOWN, cells, -1, -1, -1, -1, 0, 0, [0] * 4, 0, 0)
    r = b.reading
    n = min(max(r.cells, 1), MAX_CELLS)
    cells = [min(_mv(r.voltage_v / n), U16_UNKNOWN - 1)] * n + [U16_UNKNOWN] * (MAX_CELLS - n)
    left = int(b.time_left_s) if math.isfinite(b.time_left_s) else 0
    low = out.status.failsafes & Failsafe.BATTERY
    state = MAV.MAV_BATTERY_CHARGE_STATE_LOW if low else MAV.MAV_BATTERY_CHARGE_STATE_OK
    consumed = int(round(r.consumed_mah)) if math.isfinite(r.consumed_mah) else -1
    return (0, function, kind, I16_UNKNOWN, cells, _ca(r.current_a), consumed, -1, _pct(b.remaining_pct), left, state,
            [0] * 4, 0, 0)  # fmt: skip


def _mv(v: float) -> int:
    return min(max(int(round(v * 1000.0)), 0), U16_UNKNOWN) if math.isfinite(v) else U16_UNKNOWN


def _ca(a: float) -> int:
    return min(max(int(round(a * 100.0)), -1), 32767) if math.isfinite(a) else -1


def _pct(p: float) -> int:
    return min(max(int(round(p)), 0), 100) if math.isfinite(p) else -1
