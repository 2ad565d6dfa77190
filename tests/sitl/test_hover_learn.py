"""Issue 22: the hover throttle learnt in flight and saved at disarm, over MAVLink against real processes: a 2.9 kg
simulated vehicle (the autopilot believes 2.5 kg) hovers, lands and disarms; every ground station is sent the new
MOT_THST_HOVER, the parameter file keeps it, and the restarted autopilot reads it back."""

import json
import math
import time

import pytest

from gcs_scripts.client import VehicleClient

pytestmark = pytest.mark.sitl

TRUE_HOVER = math.sqrt(2.9 / 7.5)  # u_hover / u_max of 2.9 kg under the model's 3 x 2.5 kg g of thrust: 0.6218


def test_a_learnt_hover_throttle_is_announced_saved_and_read_back(sitl_factory):
    v = sitl_factory(sim_args=["--mass", "2.9"])
    c = v.client
    heard: list[float] = []
    c.listeners.append(
        lambda m: (
            heard.append(m.param_value) if m.get_type() == "PARAM_VALUE" and m.param_id == "MOT_THST_HOVER" else None
        )
    )
    c.wait_ready(vehicle_s=10.0)
    assert c.param_get("MOT_THST_HOVER") == 0.0  # the model's
    c.arm()
    c.takeoff(10.0)
    c.wait_altitude(10.0, 0.5, 40.0, vehicle_s=80.0)  # 40 s of hover: four of ArduCopter's time constants
    heard.clear()
    c.land()
    c.wait_landed(vehicle_s=60.0)
    c.wait(lambda s: bool(heard), 5.0, "the saved MOT_THST_HOVER announced")
    print(f"\nlearnt and saved MOT_THST_HOVER {heard[-1]:.4f} (true {TRUE_HOVER:.4f})")
    assert heard[-1] == pytest.approx(TRUE_HOVER, rel=0.01)
    path = v.proc.state_dir / "params.json"
    deadline = time.monotonic() + 5.0
    while "MOT_THST_HOVER" not in (json.loads(path.read_text())["values"] if path.exists() else {}):
        assert time.monotonic() < deadline, "MOT_THST_HOVER never reached the parameter file"
        c.pump(0.05)
    assert json.loads(path.read_text())["values"]["MOT_THST_HOVER"] == pytest.approx(heard[-1])
    v.stop_autopilot(kill=False)
    v.start_autopilot()
    again = VehicleClient(v.urls["tcp"], timeout_s=20.0).connect()
    try:
        assert again.param_get("MOT_THST_HOVER") == pytest.approx(heard[-1])
    finally:
        again.close()
