"""The core's battery and GPS monitors on their own (autopilot.core.battery, autopilot.core.gps)."""

import math

import pytest

from autopilot.core.battery import BatteryMonitor
from autopilot.core.gps import GPS_TIMEOUT_S, GpsMonitor
from autopilot.core.records import BatteryReading, GpsFix

pytestmark = pytest.mark.unit


def feed(mon, volts, t0, t1, low_volt=14.0, timer=10.0, consumed=0.0):
    """Reports at 10 Hz over [t0, t1); the first 'low' reason and its time."""
    for k in range(int(round((t1 - t0) * 10))):
        t = t0 + k / 10
        why = mon.add(BatteryReading(volts, 10.0, consumed, 4), t, 5000.0, 0.0, low_volt, timer)
        if why:
            return why, t
    return None


def test_low_voltage_needs_batt_low_timer_without_a_break():
    mon = BatteryMonitor()
    assert feed(mon, 13.9, 0.0, 9.9) is None  # below for 9.8 s
    assert feed(mon, 14.1, 9.9, 10.0) is None  # a break resets the timer
    why, t = feed(mon, 13.9, 10.0, 30.0)
    assert t == pytest.approx(20.0) and why.startswith("13.9 V")
    assert feed(mon, 13.0, 30.0, 40.0) is None  # reported once: latched
    assert mon.low


def test_voltage_check_off_at_zero_and_capacity_check():
    mon = BatteryMonitor()
    assert feed(mon, 1.0, 0.0, 20.0, low_volt=0.0) is None
    assert mon.add(BatteryReading(15.0, 10.0, 4001.0, 4), 21.0, 5000.0, 1000.0, 0.0, 10.0) == "15.0 V, 4001 mAh used"
    assert mon.state.remaining_pct == pytest.approx(19.98)
    assert mon.state.time_left_s == pytest.approx(999.0 * 3.6 / 10.0)


def test_not_judged_while_disarmed():
    mon = BatteryMonitor()
    assert mon.add(BatteryReading(15.0, 10.0, 4900.0, 4), 0.0, 5000.0, 1000.0, 0.0, 10.0, armed=False) is None
    assert not mon.low and mon.state.remaining_pct == pytest.approx(2.0)
    assert mon.add(BatteryReading(15.0, 10.0, 4900.0, 4), 0.1, 5000.0, 1000.0, 0.0, 10.0, armed=True) is not None


def test_remaining_clamped_and_time_left_unknown_at_low_current():
    mon = BatteryMonitor()
    mon.add(BatteryReading(15.0, 0.2, 6000.0, 4), 0.0, 5000.0, 0.0, 0.0, 10.0)
    assert mon.state.remaining_pct == 0.0 and math.isnan(mon.state.time_left_s)


def fix(fix_type, t=0.0):
    return GpsFix(t, fix_type, 1, 2, 100.0, 72, 120, 10 if fix_type == 3 else 0)


def test_gps_monitor_fix_changes_and_timeout():
    g = GpsMonitor()
    assert g.fix_type == 0 and not g.healthy and math.isinf(g.deadline_s)
    assert g.add(fix(1), 0.0) is None  # a receiver without a fix yet: nothing to say
    assert g.add(fix(3), 0.2) == (6, "GPS: 3D fix, 10 satellites")
    assert g.healthy and g.deadline_s == pytest.approx(0.2 + GPS_TIMEOUT_S)
    assert g.add(fix(3), 0.4) is None
    assert g.add(fix(1), 0.6)[1] == "GPS: fix lost (no 3D fix)"
    assert g.timeout()[1] == "GPS lost: no data for 4 s" and g.fix_type == 0 and math.isinf(g.deadline_s)
    assert g.timeout() is None
