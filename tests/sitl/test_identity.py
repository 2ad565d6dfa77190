"""The two identities as ground stations see them, flying real processes: every HEARTBEAT of a takeoff, hold and
landing, judged by the flight phase it arrived in (issue 12).

ArduCopter (the default): autopilot ARDUPILOTMEGA; STANDBY on the ground armed or not, ACTIVE in the air, so
QGroundControl's "flying" (armed and ACTIVE, CRITICAL or EMERGENCY) is true exactly in the air. Generic
(``--identity generic``): autopilot GENERIC and the old rule, ACTIVE whenever armed.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

pytestmark = pytest.mark.sitl

ALT_M = 5.0
QGC_FLYING = (mavlink.MAV_STATE_ACTIVE, mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY)


def fly_and_record(client) -> dict[str, list]:
    """Takeoff to ALT_M, a hold, a landing; every autopilot HEARTBEAT filed under the phase it arrived in."""
    phase = {"now": "disarmed"}
    seen: dict[str, list] = {}

    def on_msg(msg):
        if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
            seen.setdefault(phase["now"], []).append(msg)

    client.listeners.append(on_msg)
    try:
        client.wait_ready(vehicle_s=10.0)
        client.wait(lambda s: not s.armed, 5.0, "disarmed heartbeats", hold_s=2.0)
        phase["now"] = "arming"  # (the HEARTBEATs of a change are judged in neither phase)
        client.arm()
        client.wait(lambda s: s.armed, 3.0, "armed")
        phase["now"] = "armed on the ground"
        client.wait(lambda s: s.armed, 5.0, "armed on the ground", hold_s=2.0)  # two heartbeats or more
        phase["now"] = "takeoff"
        client.takeoff(ALT_M)
        client.wait(lambda s: s.true_alt_m > 1.0, 30.0, "clear of the ground")
        phase["now"] = "in the air"
        client.wait_altitude(ALT_M, 0.3, 3.0, vehicle_s=40.0)
        phase["now"] = "landing"
        client.land()
        client.wait_landed(vehicle_s=60.0)
        phase["now"] = "landed"
        client.wait(lambda s: not s.armed, 5.0, "landed and disarmed", hold_s=2.0)
    finally:
        client.listeners.remove(on_msg)
    for name in ("disarmed", "armed on the ground", "in the air", "landed"):
        assert seen.get(name), f"no HEARTBEAT while {name}"
    return seen


def statuses(seen: dict[str, list], phase: str) -> set[tuple[int, bool]]:
    return {(hb.system_status, bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)) for hb in seen[phase]}


def test_arducopter_identity_by_default(sitl):
    seen = fly_and_record(sitl.client)
    every = [hb for hbs in seen.values() for hb in hbs]
    assert {(hb.autopilot, hb.type) for hb in every} == {
        (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_QUADROTOR)
    }
    standby, active = mavlink.MAV_STATE_STANDBY, mavlink.MAV_STATE_ACTIVE
    assert statuses(seen, "disarmed") == {(standby, False)}
    assert statuses(seen, "armed on the ground") == {(standby, True)}  # QGC: not flying, Takeoff offered
    assert statuses(seen, "in the air") == {(active, True)}  # QGC: flying, Land offered
    assert statuses(seen, "landed") == {(standby, False)}
    for hb in seen["in the air"]:
        assert hb.system_status in QGC_FLYING
    # AUTOPILOT_VERSION: firmware type DEV, so QGC does not look online for a newer ArduPilot release.
    c = sitl.client
    n = c.counts.get("AUTOPILOT_VERSION", 0)
    c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    version = c.expect("AUTOPILOT_VERSION", n)
    assert version is not None and version.flight_sw_version & 0xFF == mavlink.FIRMWARE_VERSION_TYPE_DEV


def test_generic_identity_keeps_the_old_rule(sitl_factory):
    v = sitl_factory(autopilot_args=["--identity", "generic"])
    seen = fly_and_record(v.client)
    every = [hb for hbs in seen.values() for hb in hbs]
    assert {(hb.autopilot, hb.type) for hb in every} == {(mavlink.MAV_AUTOPILOT_GENERIC, mavlink.MAV_TYPE_QUADROTOR)}
    standby, active = mavlink.MAV_STATE_STANDBY, mavlink.MAV_STATE_ACTIVE
    assert statuses(seen, "disarmed") == {(standby, False)}
    assert statuses(seen, "armed on the ground") == {(active, True)}
    assert statuses(seen, "in the air") == {(active, True)}
    assert statuses(seen, "landed") == {(standby, False)}
    c = v.client
    n = c.counts.get("AUTOPILOT_VERSION", 0)
    c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    version = c.expect("AUTOPILOT_VERSION", n)
    assert version is not None and version.flight_sw_version & 0xFF == mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
