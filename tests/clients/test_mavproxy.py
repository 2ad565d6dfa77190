"""MAVProxy, unmodified and headless, driven over its console (stdin/stdout pipes).

MAVProxy listens where the autopilot sends its GCS stream (``udpin:127.0.0.1:14550+10·i``), with its state
and logs in the test's tmp folder and HOME pointed there too (no user scripts, nothing written in the repo).
A parallel pymavlink client on the autopilot's TCP port reads altitude, time and parameters independently.
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
import time

import pytest

from gcs_scripts.client import VehicleClient

from .helpers import CLIENT_SPEED, Console, before_cleanup

pytestmark = pytest.mark.clients

SPEED = CLIENT_SPEED
ALT_M, TOL_M, HOLD_S = 10.0, 0.3, 5.0
NEW_KP = 0.6


def start_mavproxy(vehicle, tmp_path) -> Console:
    if importlib.util.find_spec("MAVProxy") is None:
        pytest.fail(
            "MAVProxy is not installed: `make test` installs it headless (pip install --no-deps "
            "MAVProxy==1.8.75, its headless imports come with the test extras)",
            pytrace=False,
        )
    state = tmp_path / "mavproxy"
    home = tmp_path / "home"
    state.mkdir()
    home.mkdir()
    env = dict(os.environ, PYTHONUNBUFFERED="1", HOME=str(home))
    env.pop("DISPLAY", None)
    cmd = [
        sys.executable,
        "-m",
        "MAVProxy.mavproxy",
        f"--master={vehicle.urls['mavproxy']}",
        f"--state-basedir={state}",
    ]
    return Console(cmd, cwd=state, env=env, log_path=tmp_path / "mavproxy-console.log", name="MAVProxy")


def param_shown(mp, name: str) -> float:
    """``param show NAME`` in MAVProxy: the value in its table. MAVProxy prints its prompt from another thread, and
    the prompt can land before the name or between the value and its newline (``ALT_KP  0.6GUIDED> ``)."""
    mark = mp.send(f"param show {name}")
    rx = rf"\b{name}\s+([-+0-9.eE]+)(?:[A-Z_]+> ?)*\s*$"
    return float(mp.expect(rx, 20, mark, what=f"param show {name}")[1])


def expect_detected(mp, vehicle) -> None:
    """MAVProxy saw our autopilot (sysid, component 1) and shows its boot mode by name."""
    m = mp.expect(r"Detected vehicle (\d+):(\d+)", 60, what="vehicle detection")
    assert (int(m[1]), int(m[2])) == (vehicle.sysid, 1)
    mp.expect(r"\bMode GUIDED\b", 30, what="boot mode shown by name")


def land_with_mavproxy(mp, tcp) -> None:
    """``mode LAND`` from MAVProxy: accepted, shown by name, landed and disarmed (seen by both), "Landed" text."""
    mark = mp.send("mode LAND")
    mp.expect(r"DO_SET_MODE: ACCEPTED", 20, mark)
    mp.expect(r"\bMode LAND\b", 20, mark, what="LAND shown by name")
    landed = tcp.wait_landed(vehicle_s=60.0)
    assert landed.landed == "ON_GROUND" and not landed.armed
    mp.expect(r"\bDISARMED\b", 20, mark, what="DISARMED")
    mp.expect(r"AP: Landed", 20, mark, what="the autopilot's Landed text")


@pytest.mark.parametrize("identity", ["arducopter", "generic"])
def test_mavproxy_console_flight_modes_and_params(sitl_factory, tmp_path, identity):
    vehicle = sitl_factory(speed=SPEED, connect=False, autopilot_args=["--identity", identity])
    mp = start_mavproxy(vehicle, tmp_path)
    tcp = None
    t0 = time.monotonic()
    try:
        expect_detected(mp, vehicle)
        n_params = int(mp.expect(r"Received (\d+) parameters", 60, what="parameter download")[1])

        tcp = VehicleClient(vehicle.urls["tcp"], timeout_s=30.0).connect()
        assert n_params == len(tcp.param_list())
        tcp.wait_ready(vehicle_s=30.0)

        mark = mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", 20, mark)
        mp.expect(r"(?<!DIS)ARMED\b", 20, mark, what="ARMED")

        mark = mp.send("takeoff 10")
        mp.expect(r"NAV_TAKEOFF: ACCEPTED", 20, mark)
        held = tcp.wait_altitude(ALT_M, TOL_M, HOLD_S, vehicle_s=40.0)
        assert abs(held.alt_m - ALT_M) <= TOL_M

        # MAVProxy sees the altitude too: its last GLOBAL_POSITION_INT, printed on request.
        mark = mp.send("status GLOBAL_POSITION_INT")
        m = mp.expect(r"GLOBAL_POSITION_INT \{time_boot_ms : (\d+),.*relative_alt : (-?\d+)", 20, mark)
        assert abs(int(m[2]) / 1000.0 - ALT_M) <= TOL_M, m[0]

        # ArduCopter's other modes, by name: Pause (BRAKE) holds; RTL climbs toward RTL_ALT (15 m); LAND ends it.
        mark = mp.send("mode BRAKE")
        mp.expect(r"DO_SET_MODE: ACCEPTED", 20, mark)
        mp.expect(r"\bMode BRAKE\b", 20, mark, what="BRAKE shown by name")
        tcp.wait_altitude(ALT_M, TOL_M, 2.0, vehicle_s=20.0)
        mark = mp.send("mode RTL")
        mp.expect(r"DO_SET_MODE: ACCEPTED", 20, mark)
        mp.expect(r"\bMode RTL\b", 20, mark, what="RTL shown by name")
        tcp.wait(lambda s: s.alt_m > ALT_M + 2.0, vehicle_s=20.0, what="RTL's climb toward RTL_ALT")

        land_with_mavproxy(mp, tcp)

        # Parameters: set through MAVProxy, read back by MAVProxy and independently.
        before = tcp.param_get("ALT_KP")
        assert not math.isclose(before, NEW_KP, rel_tol=1e-6)
        mp.send(f"param set ALT_KP {NEW_KP}")
        end = time.monotonic() + 20
        value = before
        while not math.isclose(value, NEW_KP, rel_tol=1e-6):  # each read is a round trip: no sleep needed
            assert time.monotonic() < end, f"ALT_KP still {value} 20 s after MAVProxy's param set"
            value = tcp.param_get("ALT_KP")
        mark = mp.send("param fetch ALT_KP")
        m = mp.expect(r"ALT_KP = ([-+0-9.eE]+)", 20, mark, what="param fetch ALT_KP")
        assert float(m[1]) == pytest.approx(NEW_KP, rel=1e-6)
        assert param_shown(mp, "ALT_KP") == pytest.approx(NEW_KP, rel=1e-6)

        mark = mp.send("mode")
        modes = mp.expect(r"Available modes:(.*)", 20, mark)[1]
        for name in ("ALT_HOLD", "GUIDED", "LOITER", "RTL", "LAND", "BRAKE"):
            assert name in modes, f"MAVProxy's mode list lacks {name}: {modes}"
    finally:
        code = mp.close()  # end of input: MAVProxy's 'exit' needs its requireexit setting
        if tcp is not None:
            tcp.close()
    out = mp.output()
    print(
        f"\nMAVProxy flight: {n_params} parameters, wall {time.monotonic() - t0:.1f} s at lockstep speed {SPEED:g}, "
        f"exit code {code}"
    )
    assert "Traceback" not in before_cleanup(out), "MAVProxy raised an exception:\n" + mp.tail()
    assert "fence breach" not in out, "MAVProxy reported a fence breach on a vehicle without a fence"
    for name in ("GUIDED", "BRAKE", "RTL", "LAND"):
        assert f"{name}>" in out, f"MAVProxy's prompt did not show {name} by name"
    # At the end of its input MAVProxy unloads its modules and exits by itself (its main ends in sys.exit(1)).
    assert code is not None and code >= 0 and "Unloading module link" in out, (
        f"MAVProxy did not shut down by itself at the end of its input (exit code {code})"
    )
    # Its state stayed in the tmp folder given to it.
    assert (tmp_path / "mavproxy" / "mav.tlog").exists()
    assert list((tmp_path / "mavproxy").glob("mav_*.parm"))
