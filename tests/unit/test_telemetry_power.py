"""GPS_RAW_INT, BATTERY_STATUS and SYS_STATUS' GPS and battery parts, from the core's outputs (Builder)."""

import os

import pytest

os.environ.setdefault("MAVLINK20", "1")

from autopilot.core.flight import CoreInputs  # noqa: E402
from autopilot.core.records import BatteryReading, GpsFix  # noqa: E402
from autopilot.shell.streams import DATA_STREAM_GROUPS, DEFAULT_RATES_HZ  # noqa: E402
from autopilot.shell.vehicle import Vehicle, VehicleConfig  # noqa: E402
from autopilot.wire.dialect import MAV, codec  # noqa: E402

pytestmark = pytest.mark.unit

GPS_BIT, BAT_BIT = MAV.MAV_SYS_STATUS_SENSOR_GPS, MAV.MAV_SYS_STATUS_SENSOR_BATTERY
FIX = GpsFix(0.0, 3, 473977420, 85455940, 488.4567, 72, 120, 10)


@pytest.fixture
def vehicle(tmp_path):
    v = Vehicle(VehicleConfig(sysid=7, sim_port=9, gcs=[], log_dir=None, state_dir=tmp_path / "state"))
    yield v
    v.close()


def fly(v, t0, t1, gps=None, battery=None):
    """Steps at 100 Hz over [t0, t1) with a GPS report every 0.2 s and a battery report every 0.1 s."""
    for k in range(int(round((t1 - t0) * 100))):
        t = t0 + k * 0.01
        v.simclock.time_s = t
        g = gps._replace(time_s=t) if gps is not None and k % 20 == 0 else None
        b = battery if battery is not None and k % 10 == 0 else None
        v.core.step(CoreInputs(t, 1013.25, 15.0, g, b), 0.01)


def message(v, name):
    buf = v.services.downlink.frame(name, v.snapshot())
    return codec(1).decode(bytearray(buf))


def test_before_any_report(vehicle):
    fly(vehicle, 0.0, 1.0)
    gps = message(vehicle, "GPS_RAW_INT")
    assert (gps.fix_type, gps.satellites_visible, gps.eph, gps.epv, gps.lat) == (1, 0, 65535, 65535, 0)
    st = message(vehicle, "SYS_STATUS")
    assert not st.onboard_control_sensors_present & (GPS_BIT | BAT_BIT)
    assert (st.voltage_battery, st.current_battery, st.battery_remaining) == (65535, -1, -1)
    bat = message(vehicle, "BATTERY_STATUS")
    assert bat.voltages == [65535] * 10 and bat.current_battery == -1 and bat.battery_remaining == -1


def test_gps_fix_then_silence(vehicle):
    fly(vehicle, 0.0, 2.0, gps=FIX)
    gps = message(vehicle, "GPS_RAW_INT")
    assert (gps.fix_type, gps.lat, gps.lon, gps.alt, gps.eph, gps.epv, gps.satellites_visible) == (
        3, 473977420, 85455940, 488457, 72, 120, 10,
    )  # fmt: skip
    st = message(vehicle, "SYS_STATUS")
    for bits in (st.onboard_control_sensors_present, st.onboard_control_sensors_enabled,
                 st.onboard_control_sensors_health):  # fmt: skip
        assert bits & GPS_BIT  # what MAVSDK's health.is_global_position_ok reads (present and healthy)
    # The receiver falls silent at 2 s: still its last fix at 5.7 s, gone by 6.1 s (the 4 s timeout).
    fly(vehicle, 2.0, 5.7)
    assert message(vehicle, "GPS_RAW_INT").fix_type == 3
    fly(vehicle, 5.7, 6.1)
    assert message(vehicle, "GPS_RAW_INT").fix_type == 1
    st = message(vehicle, "SYS_STATUS")
    assert not (st.onboard_control_sensors_present | st.onboard_control_sensors_health) & GPS_BIT
    texts = [t for _s, t in vehicle.core.drain_events()]
    assert "GPS: 3D fix, 10 satellites" in texts and "GPS lost: no data for 4 s" in texts


def test_no_fix_reports_are_present_but_unhealthy(vehicle):
    fly(vehicle, 0.0, 1.0, gps=FIX._replace(fix_type=1, satellites=0, eph=65535, epv=65535))
    st = message(vehicle, "SYS_STATUS")
    assert st.onboard_control_sensors_present & GPS_BIT and not st.onboard_control_sensors_health & GPS_BIT
    gps = message(vehicle, "GPS_RAW_INT")
    assert (gps.fix_type, gps.satellites_visible, gps.alt) == (1, 0, 0)


def test_battery_messages(vehicle):
    fly(vehicle, 0.0, 1.0, battery=BatteryReading(15.2, 17.96, 1250.0, 4))
    bat = message(vehicle, "BATTERY_STATUS")
    assert bat.voltages == [3800] * 4 + [65535] * 6
    assert (bat.current_battery, bat.current_consumed, bat.battery_remaining) == (1796, 1250, 75)
    assert bat.battery_function == MAV.MAV_BATTERY_FUNCTION_ALL and bat.type == MAV.MAV_BATTERY_TYPE_LIPO
    assert bat.time_remaining == int(3750 * 3.6 / 17.96)
    assert bat.charge_state == MAV.MAV_BATTERY_CHARGE_STATE_OK
    st = message(vehicle, "SYS_STATUS")
    assert (st.voltage_battery, st.current_battery, st.battery_remaining) == (15200, 1796, 75)
    assert st.onboard_control_sensors_health & BAT_BIT
    vehicle.param_table.set("BATT_LOW_MAH", 4000)
    assert vehicle.core.arm(force=True).ok  # the low-battery conditions are judged while armed (AP_BattMonitor)
    fly(vehicle, 1.0, 1.2, battery=BatteryReading(15.2, 17.96, 1250.0, 4))
    st = message(vehicle, "SYS_STATUS")
    assert st.onboard_control_sensors_present & BAT_BIT and not st.onboard_control_sensors_health & BAT_BIT
    # A low battery is the battery's bit, not the altitude control's.
    assert st.onboard_control_sensors_health & MAV.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    assert message(vehicle, "BATTERY_STATUS").charge_state == MAV.MAV_BATTERY_CHARGE_STATE_LOW
    assert message(vehicle, "HEARTBEAT").system_status == MAV.MAV_STATE_CRITICAL


def test_default_rates_and_stream_groups():
    assert DEFAULT_RATES_HZ["GPS_RAW_INT"] == 2.0 and DEFAULT_RATES_HZ["BATTERY_STATUS"] == 1.0
    assert "GPS_RAW_INT" in DATA_STREAM_GROUPS[MAV.MAV_DATA_STREAM_EXTENDED_STATUS]
    assert "BATTERY_STATUS" in DATA_STREAM_GROUPS[MAV.MAV_DATA_STREAM_EXTRA3]  # where ArduPilot has it
