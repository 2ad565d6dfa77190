"""Issue 4: the parameter protocol over pymavlink against a real autopilot, and persistence."""

import json
import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from autopilot.core.params import PARAMS
from gcs_scripts.client import VehicleClient, VehicleError

pytestmark = pytest.mark.sitl


def read_by_index(c, index, wall_s=2.0):
    c.conn.mav.param_request_read_send(c.sysid, 1, b"", index)
    while True:
        m = c.recv(("PARAM_VALUE",), timeout_s=wall_s)
        if m is None or m.param_index == index:
            return m


def test_list_delivers_every_index_with_unique_names(sitl):
    values = sitl.client.param_list()
    assert list(values) == [p.name for p in PARAMS]
    assert len(set(values)) == len(PARAMS)
    assert values["ALT_KP"] == pytest.approx(0.5)


def test_read_by_name_and_by_index(sitl):
    c = sitl.client
    assert c.param_get("ALT_KD") == pytest.approx(1.3)
    idx = [p.name for p in PARAMS].index("LAND_SPEED")
    m = read_by_index(c, idx)
    assert m.param_id == "LAND_SPEED" and m.param_count == len(PARAMS)
    assert m.param_type == M.MAV_PARAM_TYPE_REAL32
    assert read_by_index(c, 9999, wall_s=0.5) is None  # unknown index: no PARAM_VALUE


@pytest.mark.parametrize(
    "name,value", [("ALT_KP", 99.0), ("ALT_KP", math.nan), ("ALT_KP", -1.0), ("NO_SUCH_PARAM", 1.0)]
)
def test_rejected_set_echoes_old_value(sitl, name, value):
    c = sitl.client
    if name == "NO_SUCH_PARAM":
        with pytest.raises(VehicleError):
            c.param_set(name, value, timeout_s=1.0)
        return
    with pytest.raises(VehicleError) as e:
        c.param_set(name, value)
    assert "stays 0.5" in str(e.value)
    assert c.param_get(name) == pytest.approx(0.5)


def test_set_echoes_applies_live_and_survives_restart(sitl):
    c = sitl.client
    assert c.param_set("ALT_KP", 0.7) == pytest.approx(0.7)
    assert c.param_get("ALT_KP") == pytest.approx(0.7)
    path = sitl.proc.state_dir / "params.json"
    deadline = time.monotonic() + 5.0
    while not path.exists() and time.monotonic() < deadline:
        c.pump(0.05)  # the writer thread saves within 100 ms; wait on the file, with a timeout
    stored = json.loads(path.read_text())
    assert stored["values"]["ALT_KP"] == pytest.approx(0.7)
    sitl.stop_autopilot(kill=False)
    sitl.start_autopilot()
    c2 = VehicleClient(sitl.urls["tcp"], timeout_s=20.0).connect()
    try:
        assert c2.param_get("ALT_KP") == pytest.approx(0.7)
    finally:
        c2.close()


def test_corrupt_parameter_file_is_set_aside_with_warning(sitl_factory):
    sitl = sitl_factory(client="gcs")
    c = sitl.client  # its UDP port stays bound across the restart, so it hears the boot-time warning
    sitl.stop_autopilot(kill=True)
    path = sitl.proc.state_dir / "params.json"
    path.write_text("{ not json")
    n = len(c.state.texts)
    sitl.start_autopilot()
    c.wait(
        lambda s: any("using defaults" in t for t in s.texts[n:]), 10.0, "warning about the corrupt file", wall_s=20.0
    )
    assert c.param_get("ALT_KP") == pytest.approx(0.5)  # defaults loaded
    assert list(sitl.proc.state_dir.glob("params.json.corrupt-*"))
