"""Issue 3: the flight core flying as two real processes over MAVLink (lockstep and realtime)."""

import pytest

pytestmark = pytest.mark.sitl


def fly_takeoff_hold_land(client, alt_m=10.0, tol_m=0.3, hold_s=5.0, land_speed_cms=None):
    if land_speed_cms is not None:
        client.param_set("LAND_SPEED", land_speed_cms)  # cm/s, ArduCopter's unit
    client.wait_ready(vehicle_s=10.0)
    client.arm()
    client.takeoff(alt_m)
    # Both the reported estimate and the sim's truth (SIM_STATE) within ±tol for hold_s of vehicle time.
    held = client.wait_altitude(alt_m, tol_m, hold_s, vehicle_s=40.0, truth=True)
    client.land()
    client.wait_landed(vehicle_s=60.0)
    return held


def test_lockstep_flight_takeoff_hold_land(sitl):
    held = fly_takeoff_hold_land(sitl.client)
    assert abs(held.alt_m - 10.0) <= 0.3 and abs(held.true_alt_m - 10.0) <= 0.3
    s = sitl.client.state
    assert s.landed == "ON_GROUND" and not s.armed
    assert s.true_alt_m == pytest.approx(0.0, abs=0.05)
    assert sitl.tlogs(), "the autopilot wrote no tlog"
    # The autopilot's sequence numbers on this link have no gaps (frames for the tlog alone once made the
    # client count 60 % "loss"); one link, so every frame the autopilot numbered came here.
    conn = sitl.client.conn
    assert conn.mav_count > 1000
    assert conn.mav_loss <= 0.001 * conn.mav_count, (conn.mav_loss, conn.mav_count)


def test_realtime_flight_takeoff_hold_land(sitl_factory):
    v = sitl_factory(realtime=True)
    # Real time is real time: 5 m and LAND_SPEED's fastest, 0.95 m/s, keep the test near 15 s instead of 35 s.
    fly_takeoff_hold_land(v.client, alt_m=5.0, tol_m=0.5, land_speed_cms=95)
    assert v.client.state.landed == "ON_GROUND"


def test_arm_refused_before_prearm_and_unknown_command(sitl):
    c = sitl.client
    from gcs_scripts.client import CommandError

    with pytest.raises(CommandError) as err:
        c.takeoff(10.0)  # not armed
    assert err.value.result == 2 and "not armed" in err.value.reason
    with pytest.raises(CommandError) as err:
        c.command(31999)
    assert err.value.result == 3  # UNSUPPORTED
