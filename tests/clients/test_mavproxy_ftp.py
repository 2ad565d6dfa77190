"""MAVProxy 1.8.75, unmodified and headless, fetching the parameters over MAVLink FTP (``@PARAM/param.pck``).

MAVProxy downloads the parameters over FTP at connect when its ``ftp`` module is loaded (it is by default), and
``param ftp`` does it again on request; both print ``Received N parameters (ftp)``. It asks for
``@PARAM/param.pck?withdefaults=1`` and saves the defaults the file carries to ``defaults.parm``: only the FTP file
holds the defaults, so that file shows the values came over FTP and not by PARAM_VALUE.
"""

from __future__ import annotations

import time

import pytest

from autopilot.core.params import PARAMS, SPECS, ParamSet
from autopilot.wire import parampck
from gcs_scripts.client import VehicleClient

from .helpers import CLIENT_SPEED, before_cleanup
from .test_mavproxy import expect_detected, param_shown, start_mavproxy

pytestmark = pytest.mark.clients

SPEED = CLIENT_SPEED
CHANGED = {"ALT_KP": 0.6, "TKOFF_ALT": 12.5}


def ftp_fetched(vehicle) -> str:
    """The line MAVProxy prints when an FTP download for this vehicle has replaced its table ("Received N
    parameters (ftp)" comes first, but from each system MAVProxy keeps a table for: at connect also one for system
    0, before it detects the vehicle, and that download can finish first)."""
    return rf"Saved (\d+) parameters to .*mav_{vehicle.sysid}_1\.parm"


def test_mavproxy_fetches_parameters_over_ftp(sitl_factory, tmp_path):
    vehicle = sitl_factory(speed=SPEED, connect=False)
    mp = start_mavproxy(vehicle, tmp_path)
    tcp = None
    t0 = time.monotonic()
    try:
        expect_detected(mp, vehicle)
        fetched = ftp_fetched(vehicle)
        assert int(mp.expect(fetched, 60, what="parameter download over FTP at connect")[1]) == len(PARAMS)
        connect_s = time.monotonic() - t0

        tcp = VehicleClient(vehicle.urls["tcp"], timeout_s=30.0).connect()
        for name, value in CHANGED.items():
            assert tcp.param_set(name, value) == pytest.approx(value)
        mark = mp.send("param ftp")
        assert int(mp.expect(fetched, 30, mark, what="param ftp")[1]) == len(PARAMS)
        for name, value in CHANGED.items():
            assert param_shown(mp, name) == pytest.approx(value, rel=1e-6)
        assert param_shown(mp, "LAND_SPEED") == pytest.approx(SPECS["LAND_SPEED"].default, rel=1e-6)
        assert param_shown(mp, "FS_GCS_TIMEOUT") == pytest.approx(SPECS["FS_GCS_TIMEOUT"].default, rel=1e-6)

        mark = mp.send("ftp list @PARAM")
        size = int(mp.expect(r"param\.pck\s+(\d+)", 20, mark, what="ftp list @PARAM")[1])
        table = ParamSet()
        for name, value in CHANGED.items():
            table.set(name, value)
        assert size == len(parampck.pack(table.items()))  # the listing gives the file's own size
    finally:
        mp.close()
        if tcp is not None:
            tcp.close()
    out = mp.output()
    assert "Traceback" not in before_cleanup(out), "MAVProxy raised an exception:\n" + mp.tail()
    assert "ftp open failed" not in out and "burst Nack" not in out, mp.tail()
    # The defaults MAVProxy saved came from the FTP file (PARAM_VALUE carries no defaults): the table's, for the
    # changed parameters too.
    [defaults] = list(tmp_path.rglob("defaults.parm"))
    saved = dict(line.split()[:2] for line in defaults.read_text().splitlines() if line.strip())
    assert set(saved) == {spec.name for spec in PARAMS}
    for name in CHANGED:
        assert float(saved[name]) == pytest.approx(SPECS[name].default, rel=1e-6)
    print(f"\nMAVProxy: {len(PARAMS)} params over FTP at connect, {connect_s:.1f} s wall after start; file {size} B")
