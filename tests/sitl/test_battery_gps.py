"""Issue 12: the sim's battery and GPS receiver with real processes — a small pack drained to the failsafe, the
GPS fix lost in flight, a receiver that falls silent, ARMING_GPS."""

import pytest

from gcs_scripts.errors import CommandError

from .test_failsafes import FAULT_SPEED, climb_to, truth

pytestmark = pytest.mark.sitl

GPS_BIT = 32  # MAV_SYS_STATUS_SENSOR_GPS
BATTERY_BIT = 1 << 25  # MAV_SYS_STATUS_SENSOR_BATTERY


def record(c, kind):
    """Every ``kind`` message from now on, in a list."""
    seen = []
    c.listeners.append(lambda m: seen.append(m) if m.get_type() == kind else None)
    return seen


def test_small_pack_drains_to_the_failsafe_lands_and_disarms(sitl_factory):
    v = sitl_factory(sim_args=["--battery-mah", "300"])
    c = v.client
    for name, value in (("BATT_CAPACITY", 300), ("BATT_LOW_MAH", 150), ("BATT_FS_LOW_ACT", 1)):
        c.param_set(name, value)
    status = record(c, "SYS_STATUS")
    batteries = record(c, "BATTERY_STATUS")
    climb_to(c, 5.0)
    low = c.wait(lambda s: any(t.startswith("Battery low") for t in s.texts), vehicle_s=90.0, what="Battery low")
    assert any(t.startswith("Battery low") and t.endswith("LAND") for t in low.texts)
    c.wait(lambda s: s.mode == "LAND", vehicle_s=2.0, what="LAND")
    assert c.state.system_status == 5  # MAV_STATE_CRITICAL in the failsafe
    c.wait_landed(vehicle_s=60.0)
    remaining = [m.battery_remaining for m in status if m.battery_remaining >= 0]
    assert remaining[0] > 90 and remaining[-1] < 50  # 300 mAh pack: low below 150 mAh left
    assert all(b <= a for a, b in zip(remaining, remaining[1:]))  # falling, never rising
    last = status[-1]
    assert last.onboard_control_sensors_present & BATTERY_BIT and not last.onboard_control_sensors_health & BATTERY_BIT
    assert 13.0 < last.voltage_battery / 1000.0 < 16.8
    b = batteries[-1]
    assert [x for x in b.voltages if x != 65535] == [b.voltages[0]] * 4 and b.current_consumed > 150
    assert b.charge_state == 2  # MAV_BATTERY_CHARGE_STATE_LOW
    with pytest.raises(CommandError):
        c.arm()  # refused while the pack is low, as ArduPilot does
    assert any("battery low" in t for t in c.state.texts)


def test_gps_fix_lost_in_flight_is_reported_and_the_vehicle_holds_on_the_barometer(sitl_factory):
    v = sitl_factory(speed=FAULT_SPEED, sim_args=["--gps-fail-at", "30"])
    c = v.client
    status = record(c, "SYS_STATUS")
    gps = record(c, "GPS_RAW_INT")
    climb_to(c, 6.0)
    assert c.state.time_s < 30.0
    assert gps[-1].fix_type == 3 and gps[-1].satellites_visible == 10
    assert status[-1].onboard_control_sensors_health & GPS_BIT
    c.wait(lambda s: "GPS: fix lost (no 3D fix)" in s.texts, vehicle_s=30.0, what="fix lost text")
    c.wait(lambda s: gps[-1].fix_type == 1 and not status[-1].onboard_control_sensors_health & GPS_BIT,
           vehicle_s=1.0, what="NO_FIX and the GPS bit unhealthy")  # fmt: skip
    assert status[-1].onboard_control_sensors_present & GPS_BIT  # the receiver still reports (without a fix)
    c.wait_altitude(6.0, 0.3, 5.0, vehicle_s=20.0, truth=True)  # keeps flying on the barometer
    assert c.state.mode == "GUIDED" and c.state.armed and c.state.system_status != 5
    assert max(abs(alt - 6.0) for t, alt, _climb in truth(v) if t > 30.0) < 0.3


def test_silent_gps_is_lost_after_the_timeout_and_arming_gps_refuses(sitl_factory):
    v = sitl_factory(speed=FAULT_SPEED, sim_args=["--gps-fail-at", "30", "--gps-fail-silent"])
    c = v.client
    status = record(c, "SYS_STATUS")
    gps = record(c, "GPS_RAW_INT")
    c.param_set("ARMING_GPS", 1)
    c.wait(lambda s: bool(gps) and gps[-1].fix_type == 3, vehicle_s=5.0, what="3D fix")
    c.wait(lambda s: "GPS lost: no data for 4 s" in s.texts, vehicle_s=45.0, what="GPS lost text")
    t_lost = c.state.time_s
    assert 33.6 <= t_lost <= 34.3  # the last fix at 29.8 s, silent from 30 s, lost 4 s after that fix
    c.wait(lambda s: gps[-1].fix_type == 1 and not status[-1].onboard_control_sensors_present & GPS_BIT,
           vehicle_s=1.0, what="NO_FIX and the GPS bits gone")  # fmt: skip
    with pytest.raises(CommandError):
        c.arm()
    assert any("GPS: need 3D fix" in t for t in c.state.texts)
    c.param_set("ARMING_GPS", 0)
    c.arm()  # a missing GPS is not a pre-arm failure unless ARMING_GPS is set
    c.wait(lambda s: s.armed, vehicle_s=2.0, what="armed")
