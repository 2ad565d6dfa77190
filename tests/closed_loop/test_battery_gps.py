"""The battery failsafe and the GPS receiver's health in the flight core, flown in process (ClosedLoop with the
sim's battery and GPS models)."""

import numpy as np
import pytest

from autopilot.core.flight import Failsafe, FlightState, Mode
from autopilot.core.params import ParamSet
from sim_bridge.batch.closed_loop import ClosedLoop
from sim_bridge.plant.battery import BatteryConfig
from sim_bridge.plant.gps import GpsConfig

pytestmark = pytest.mark.closed_loop


def texts(core):
    return [t for _sev, t in core.events]


def small_pack(action, low_mah=150.0):
    params = ParamSet({"BATT_CAPACITY": 300, "BATT_LOW_MAH": low_mah, "BATT_FS_LOW_ACT": action})
    return ClosedLoop(params, battery=BatteryConfig(capacity_mah=300.0), gps=GpsConfig())


def test_small_pack_drains_to_the_failsafe_and_the_vehicle_lands_and_disarms():
    loop = small_pack(action=1)
    loop.arm_and_takeoff(5.0)
    remaining = []
    low = loop.run_until(lambda o: bool(o.status.failsafes & Failsafe.BATTERY), timeout_s=120.0)
    assert low and loop.core.mode == Mode.LAND
    t_low = loop.time_s
    text = next(t for t in texts(loop.core) if t.startswith("Battery low"))
    assert "mAh used" in text and text.endswith("LAND")
    # The remaining percentage fell with the charge used: 300 mAh pack, low below 150 mAh left (50 %).
    remaining = [loop.last.battery.remaining_pct]
    assert remaining[0] < 50.0
    assert loop.run_until(lambda o: not o.armed, timeout_s=60.0)
    assert loop.plant.alt_m == 0.0 and loop.core.state == FlightState.ON_GROUND
    assert loop.last.battery.remaining_pct < remaining[0]
    # Hover at about 17 A: 150 mAh (540 A·s) take about half a minute after the climb.
    assert 20.0 < t_low < 60.0
    # Arming stays refused with the pack low (ArduPilot's battery failsafe pre-arm check).
    assert "battery low" in loop.core.prearm_failures()
    assert not loop.core.arm().ok


def test_warn_only_keeps_flying():
    loop = small_pack(action=0)
    loop.arm_and_takeoff(5.0)
    assert loop.run_until(lambda o: bool(o.status.failsafes & Failsafe.BATTERY), timeout_s=120.0)
    loop.run_for(5.0)
    assert loop.core.mode == Mode.GUIDED and loop.core.armed and abs(loop.plant.alt_m - 5.0) < 0.3
    assert any(t.startswith("Battery low") and not t.endswith("LAND") for t in texts(loop.core))


def test_low_on_the_ground_disarms():
    loop = small_pack(action=1, low_mah=0.0)
    loop.run_until(lambda o: not loop.core.prearm_failures(), timeout_s=5.0)
    assert loop.core.arm().ok
    loop.core.params.set("BATT_LOW_MAH", 300.0)  # low as soon as any charge is used
    assert loop.run_until(lambda o: not o.armed, timeout_s=0.3)  # at the next report, not by auto-disarm
    assert loop.core.failsafes & Failsafe.BATTERY and loop.core.state == FlightState.ON_GROUND


def test_battery_record_follows_the_pack():
    loop = small_pack(action=0, low_mah=0.0)
    loop.arm_and_takeoff(5.0)
    loop.run_for(20.0)
    b = loop.last.battery
    assert b.reading.cells == 4 and 14.0 < b.reading.voltage_v < 16.8
    assert 14.0 < b.reading.current_a < 20.0
    assert b.remaining_pct == pytest.approx(100.0 * (1 - b.reading.consumed_mah / 300.0))
    assert b.time_left_s == pytest.approx((300.0 - b.reading.consumed_mah) * 3.6 / b.reading.current_a)


def test_gps_fix_status_and_arming_gps():
    without = ClosedLoop(ParamSet({"ARMING_GPS": 1}))
    without.run_for(3.0)
    assert without.core.prearm_failures() == ["GPS: need 3D fix"]
    res = without.core.arm()
    assert not res.ok and res.reason == "PreArm: GPS: need 3D fix"
    assert without.last.status.gps_fix_type == 0 and not without.last.status.gps_healthy

    loop = ClosedLoop(ParamSet({"ARMING_GPS": 1}), gps=GpsConfig())
    loop.run_for(3.0)
    st = loop.last.status
    assert st.gps_fix_type == 3 and st.gps_healthy and loop.last.gps.satellites == 10
    assert "GPS: 3D fix, 10 satellites" in texts(loop.core)
    assert loop.core.arm().ok


@pytest.mark.parametrize("silent", [False, True])
def test_gps_loss_in_flight_is_reported_and_the_vehicle_holds_on_the_barometer(silent):
    loop = ClosedLoop(gps=GpsConfig())
    loop.arm_and_takeoff(8.0)
    loop.run_until(lambda o: o.state == FlightState.IN_AIR, timeout_s=30.0)
    loop.run_for(3.0)
    loop.gps.failed, loop.gps.silent = True, silent
    t0 = loop.time_s
    if silent:
        assert loop.run_until(lambda o: o.status.gps_fix_type == 0, timeout_s=5.0)
        assert loop.time_s - t0 == pytest.approx(4.0, abs=0.25)  # the GPS timeout
        assert "GPS lost: no data for 4 s" in texts(loop.core)
    else:
        assert loop.run_until(lambda o: o.status.gps_fix_type == 1, timeout_s=0.25)
        assert "GPS: fix lost (no 3D fix)" in texts(loop.core)
    assert not loop.last.status.gps_healthy and not loop.last.status.failsafes
    alts = []
    for _ in range(1000):
        loop.tick()
        alts.append(loop.plant.alt_m)
    assert np.max(np.abs(np.array(alts) - 8.0)) < 0.3 and loop.core.mode == Mode.GUIDED
    loop.gps.failed = loop.gps.silent = False
    assert loop.run_until(lambda o: o.status.gps_healthy, timeout_s=0.5)
