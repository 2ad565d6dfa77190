"""How the ground-station tools turn failures into exit codes and one-line messages, without a vehicle.

The client and the procedures raise their own errors carrying what happened as fields; only the command-line
layer (``gcs_scripts.cli_support``) maps them: NoVehicle 3, bad usage 2, any other client error 1, Ctrl-C 130.
The connect loop is tried on a loopback TCP port nothing listens on.
"""

from __future__ import annotations

import argparse
import io
import json
import socket
import time

import pytest

from gcs_scripts import cli_support
from gcs_scripts.client import CommandError, Deadline, NoVehicle, VehicleClient, VehicleError, WaitTimeout, mavlink
from gcs_scripts.procedures import BadTarget, WrongState

pytestmark = pytest.mark.unit


def run_failing(exc: BaseException, json_out: bool = True) -> tuple[int, dict | str, str]:
    """A command whose ``run`` raises ``exc``, through the CLI's one runner; (exit code, JSON object, stderr)."""

    def run(_ctx):
        raise exc

    out, err = io.StringIO(), io.StringIO()
    code = cli_support.execute("takeoff", argparse.Namespace(json=json_out, timeout=5.0), run, out=out, err=err)
    return code, (json.loads(out.getvalue()) if json_out else out.getvalue()), err.getvalue()


@pytest.mark.parametrize(
    "exc,code",
    [
        (NoVehicle("cannot open udpin:127.0.0.1:1: Permission denied", url="udpin:127.0.0.1:1"), 3),
        (cli_support.UsageError("--url 'serial0': use udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT"), 2),
        (BadTarget(0.0), 2),
        (WrongState("the vehicle is not flying (ON_GROUND): take off first", "ON_GROUND"), 1),
        (WaitTimeout("altitude 5 ± 0.3 m for 3 s: not reached within 40 s of vehicle time"), 1),
        (CommandError(mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_RESULT_DENIED, "not armed"), 1),
        (VehicleError("parameter X: no PARAM_VALUE (unknown name?)"), 1),
        (cli_support.GcsError("refusing to write parameters while the vehicle is in the air", in_air=True), 1),
        (KeyboardInterrupt(), 130),
        (ConnectionResetError(104, "Connection reset by peer"), 1),
    ],
)
def test_each_failure_maps_to_its_exit_code_and_one_json_object(exc, code):
    rc, obj, err = run_failing(exc)
    assert rc == code and obj["exit_code"] == code and obj["ok"] is False and obj["command"] == "takeoff"
    assert err.startswith("vtol-gcs takeoff: ") and err.count("\n") == 1 and obj["error"] in err


def test_no_vehicle_is_worded_for_the_command_line_from_its_fields():
    link = NoVehicle("x", url="tcp:127.0.0.1:5760", waiting_for="link", cause="Connection refused", budget_s=1.5)
    heartbeat = NoVehicle("y", url="udpin:127.0.0.1:14550", waiting_for="heartbeat", budget_s=2.0)
    assert cli_support.describe_failure(link) == (
        "no vehicle on tcp:127.0.0.1:5760 within --timeout 1.5 s: connection refused (is vtol-sitl running?)",
        3,
        {},
    )
    assert cli_support.describe_failure(heartbeat)[0] == (
        "no vehicle heartbeat on udpin:127.0.0.1:14550 within --timeout 2 s (is vtol-sitl running?)"
    )
    assert cli_support.describe_failure(NoVehicle("the vehicle exited (code 1)"))[0] == "the vehicle exited (code 1)"


def test_bad_target_and_json_fields():
    assert cli_support.describe_failure(BadTarget(-1.0)) == ("--alt -1: must be above 0 m (above home)", 2, {})
    assert str(BadTarget(-1.0)) == "altitude -1 m: must be above 0 m (above home)"  # the library's own words
    _, obj, _ = run_failing(cli_support.GcsError("lost", samples=4))
    assert obj["samples"] == 4


def test_command_error_has_structured_fields_and_the_cli_uses_them():
    e = CommandError(mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_RESULT_DENIED, "PreArm: baro: not healthy")
    assert (e.command, e.result, e.reason) == (22, mavlink.MAV_RESULT_DENIED, "PreArm: baro: not healthy")
    assert e.command_name == "NAV_TAKEOFF" and e.result_name == "DENIED"
    assert e.outcome == "DENIED (PreArm: baro: not healthy)"
    assert str(e) == "command 22: DENIED (PreArm: baro: not healthy)"
    message, code, data = cli_support.describe_failure(e)
    assert message == "NAV_TAKEOFF refused: DENIED (PreArm: baro: not healthy)" and code == 1
    assert data == {"command_id": 22, "result": mavlink.MAV_RESULT_DENIED, "reason": "PreArm: baro: not healthy"}
    lost = CommandError(mavlink.MAV_CMD_NAV_LAND, None, "after 4 tries")
    assert str(lost) == "command 21: no COMMAND_ACK (after 4 tries)"
    assert cli_support.describe_failure(lost)[0] == "NAV_LAND refused: no COMMAND_ACK"
    assert CommandError(59999, 4).command_name == "59999" and CommandError(59999, 4).outcome == "FAILED"


def _closed_tcp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # bound, never listened: a connect is refused
    return port


def test_connect_loop_gives_up_within_its_deadline_on_a_closed_tcp_port():
    url = f"tcp:127.0.0.1:{_closed_tcp_port()}"
    t0 = time.monotonic()
    with pytest.raises(NoVehicle) as caught:
        VehicleClient(url, deadline=Deadline(1.0)).connect()
    elapsed = time.monotonic() - t0
    assert 0.5 < elapsed <= 1.0  # retried until a little before the deadline, and not past it
    e = caught.value
    assert (e.url, e.waiting_for, e.budget_s) == (url, "link", 1.0) and e.cause == "Connection refused"
    assert str(e) == f"cannot connect to {url}: Connection refused (is vtol-sitl running?)"
    # Without a deadline the client's timeout_s is the budget, as before.
    t0 = time.monotonic()
    with pytest.raises(NoVehicle):
        VehicleClient(url, timeout_s=0.5)
    assert time.monotonic() - t0 <= 0.5


def test_connect_loop_stops_at_once_when_the_watchdog_says_the_vehicle_is_gone():
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    port = udp.getsockname()[1]
    udp.close()
    client = VehicleClient(f"udpin:127.0.0.1:{port}", deadline=Deadline(30.0))
    client.watchdog = lambda: "the vehicle exited (code 1) before it answered"
    t0 = time.monotonic()
    try:
        with pytest.raises(NoVehicle, match="exited") as caught:
            client.connect()
    finally:
        client.close()
    assert time.monotonic() - t0 < 1.0 and caught.value.waiting_for == ""
