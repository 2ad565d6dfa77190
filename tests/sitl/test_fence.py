"""Issue 21, must-show 5, with real processes: the altitude fence refuses a mission item above FENCE_ALT_MAX at
upload (MAV_MISSION_INVALID_PARAM7) and a GUIDED target above it (DENIED); a breach switches to RTL, which is
announced and shown in SYS_STATUS's geofence bit (not as a CRITICAL HEARTBEAT), and lands under the fence."""

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from gcs_scripts.errors import CommandError
from gcs_scripts.mission_files import MissionItem
from gcs_scripts.mission_protocol import MissionError

from .test_failsafes import sent_texts

pytestmark = pytest.mark.sitl

REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FENCE = M.MAV_SYS_STATUS_GEOFENCE


def plan(top_m: float) -> list[MissionItem]:
    return [
        MissionItem(0, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_WAYPOINT, z=500.0),
        MissionItem(1, REL, M.MAV_CMD_NAV_TAKEOFF, z=10.0),
        MissionItem(2, REL, M.MAV_CMD_NAV_WAYPOINT, z=top_m),
        MissionItem(3, REL, M.MAV_CMD_NAV_LAND),
    ]


def sys_status(c):
    msg = c.recv(("SYS_STATUS",), timeout_s=5.0)
    assert msg is not None, "no SYS_STATUS"
    return msg


def test_fence_refuses_an_item_and_a_target_above_it_and_a_breach_flies_rtl(sitl):
    c = sitl.client
    c.param_set("FENCE_ENABLE", 1)
    c.param_set("FENCE_ALT_MAX", 15)
    c.param_set("RTL_LOIT_TIME", 1000)  # ms
    with pytest.raises(MissionError) as refused:
        c.mission_upload(plan(20.0))
    assert refused.value.result == M.MAV_MISSION_INVALID_PARAM7
    c.mission_upload(plan(15.0))  # at the ceiling: accepted
    s = sys_status(c)
    assert s.onboard_control_sensors_present & s.onboard_control_sensors_enabled & FENCE
    assert s.onboard_control_sensors_health & FENCE
    c.wait_ready()
    c.arm()
    with pytest.raises(CommandError) as denied:
        c.takeoff(16.0)
    assert denied.value.result == M.MAV_RESULT_DENIED
    c.takeoff(10.0)
    c.wait_altitude(10.0, 0.3, 1.0, vehicle_s=40.0)
    c.change_altitude(14.0)  # under the fence
    c.wait(lambda s: s.alt_m > 12.5, vehicle_s=20.0, what="the climb to 14 m")
    c.param_set("FENCE_ALT_MAX", 12)  # the ceiling lowered under the vehicle: a breach
    c.wait(lambda s: s.mode == "RTL", vehicle_s=5.0, what="RTL after the breach")
    s = sys_status(c)
    assert not s.onboard_control_sensors_health & FENCE, "geofence bit healthy while breached"
    assert c.state.system_status == M.MAV_STATE_ACTIVE  # a breach is not CRITICAL (ArduCopter)
    c.wait(lambda s: s.alt_m < 10.3, vehicle_s=20.0, what="RTL's return under the fence (12 - FENCE_MARGIN)")
    c.wait_landed(vehicle_s=90.0)
    texts = sent_texts(sitl)
    assert "Mission rejected: item 2: altitude 20 m above FENC" in texts  # in 50-character chunks, as ArduPilot
    assert "Max Alt fence breached" in texts and "Fence breach cleared" in texts
    assert "RTL: returning at 10.0 m" in texts
