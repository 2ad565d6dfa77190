"""``vtol-gcs mission`` against a real lockstep vehicle: every example mission uploaded (both file formats),
downloaded back, started and flown to its end; then ``vtol-gcs analyze`` on the vehicle's tlog reports each item
reached within WP_ALT_ACC on the estimate and each hold honoured within a tick.

One vehicle for the module; each test stands alone (a flight it needs that no test before it flew, it flies). The
commands run in-process (``gcs_scripts.cli.main``) on the vehicle's TCP port, each with its own connection, as a user
would run them one after the other.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from gcs_scripts import cli
from gcs_scripts.client import VehicleClient, mavlink
from gcs_scripts.mission_files import read_mission, read_waypoints, renumber, write_waypoints

pytestmark = pytest.mark.sitl

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "missions"
FLIGHTS = (  # each example once, in the format named
    "six_items.plan",
    "survey_three_levels.waypoints",
    "loiter_to_alt.plan",
    "do_jump_loop.waypoints",
)
TICK_S = 0.01  # the fixture's vehicle runs at the default 100 Hz


def gcs(*argv: str) -> tuple[int, dict]:
    """``vtol-gcs ARGV --json`` in-process; (exit code, its one JSON object). Its stdout is captured here, so a
    module-scoped fixture can run it too."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cli.main([*argv, "--json"])
    lines = out.getvalue().strip().splitlines()
    assert lines, f"vtol-gcs {' '.join(argv)} printed nothing on stdout"
    return code, json.loads(lines[-1])


class Flights:
    """The example flights flown on the module's vehicle, in the order flown: ``fly(name)`` uploads and starts one
    (``mission start``'s JSON), ``done`` maps each name flown to it. A test that needs a flight flies it if no test
    before it did, so each test stands alone and the module flies each example once."""

    def __init__(self, vehicle) -> None:
        self.vehicle = vehicle
        self.done: dict[str, dict] = {}

    def fly(self, name: str, upload: bool = True) -> dict:
        url = self.vehicle.urls["tcp"]
        if upload:
            code, up = gcs("mission", "upload", str(EXAMPLES / name), "--url", url)
            assert code == 0 and up["ok"], up
        code, run = gcs("mission", "start", "--url", url, "--timeout", "300")
        assert code == 0 and run["ok"], run
        self.done[name] = run
        return run

    def get(self, name: str) -> dict:
        return self.done[name] if name in self.done else self.fly(name)


@pytest.fixture(scope="module")
def flown(shared_vehicle) -> Flights:
    """The module's flights. The fixture's link asks for the estimate at the tick rate, so the tlog holds the
    estimate of the very tick each item was reached in."""
    shared_vehicle.client.set_message_rate(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1.0 / TICK_S)
    return Flights(shared_vehicle)


@pytest.mark.parametrize("name", FLIGHTS)
def test_upload_download_start(shared_vehicle, tmp_path, flown, name):
    url = shared_vehicle.urls["tcp"]
    path = EXAMPLES / name
    code, up = gcs("mission", "upload", str(path), "--url", url)
    assert code == 0 and up["ok"], up
    items = read_mission(path).items
    assert up["items"] == len(items) - 1

    copy = tmp_path / "downloaded.waypoints"
    code, down = gcs("mission", "download", str(copy), "--url", url)
    assert code == 0, down
    back = read_waypoints(copy).items
    # item 0 comes back as the vehicle's home; the items flown come back as uploaded
    assert len(back) == len(items) and all(a.same_as(b) for a, b in zip(back[1:], items[1:]))

    code, st = gcs("mission", "status", "--url", url)
    assert code == 0 and st["count"] == len(items) - 1, st

    run = flown.fly(name, upload=False)  # the mission uploaded above
    assert run["landed"] == "ON_GROUND" and run["armed"] is False
    assert run["reached"], f"{name}: no MISSION_ITEM_REACHED seen during the flight"
    # the progress line's time left, as estimated at the start, within a tenth of the flight
    assert abs(run["estimated_s"] - run["duration_s"]) <= 0.1 * run["duration_s"], run
    print(
        f"\n{name}: flown in {run['duration_s']:.1f} s of vehicle time, estimated {run['estimated_s']:.1f} s at start"
    )


def test_set_current_moves_the_current_item(shared_vehicle):
    url = shared_vehicle.urls["tcp"]
    assert gcs("mission", "upload", str(EXAMPLES / "six_items.plan"), "--url", url)[0] == 0
    shared_vehicle.client.catch_up(wall_s=10.0)  # idle while the tools flew: read what queued up on its link first
    shared_vehicle.client.mission_set_current(3)  # MAV_CMD_DO_SET_MISSION_CURRENT, accepted on the ground
    code, st = gcs("mission", "status", "--url", url)
    assert code == 0 and st["seq"] == 3 and st["total"] == 6, st


def test_start_ends_when_the_vehicle_leaves_auto(shared_vehicle, tmp_path):
    """A pilot's mode change mid-mission: ``mission start`` fails at once, saying where and to what."""
    items = read_mission(EXAMPLES / "six_items.plan").items
    home, takeoff = items[0], items[1]
    loiter = replace(takeoff, seq=2, command=mavlink.MAV_CMD_NAV_LOITER_UNLIM, z=4.0)
    path = tmp_path / "loiter_forever.waypoints"
    write_waypoints(path, [home, replace(takeoff, z=4.0), loiter])
    url = shared_vehicle.urls["tcp"]
    cmd = [sys.executable, "-m", "gcs_scripts", "mission"]
    assert subprocess.run([*cmd, "upload", str(path), "--url", url], capture_output=True, timeout=60).returncode == 0
    run = subprocess.Popen([*cmd, "start", "--url", url, "--json"], stdout=subprocess.PIPE, text=True)
    client = VehicleClient(url, timeout_s=20.0).connect()  # a fresh link: nothing stale queued on it
    try:
        # On wall time: the command is a new process, and a full-speed vehicle flies a minute of vehicle time while
        # a loaded machine starts it.
        client.wait(
            lambda s: s.mode == "AUTO" and abs(s.alt_m - 4.0) < 0.3, 1e9, "AUTO at 4 m", wall_s=60.0, hold_s=1.0
        )
        client.set_mode("LOITER")
        out, _ = run.communicate(timeout=60)
        res = json.loads(out.strip().splitlines()[-1])
        assert run.returncode == 1 and "mission interrupted at item 2: the vehicle switched to LOITER" in res["error"]
        client.land()
        client.wait_landed(vehicle_s=60.0)
    finally:
        client.close()
        if run.poll() is None:
            run.kill()


def test_start_without_takeoff_is_refused_with_the_reason(shared_vehicle, tmp_path):
    url = shared_vehicle.urls["tcp"]
    items = read_mission(EXAMPLES / "six_items.plan").items
    path = tmp_path / "no_takeoff.waypoints"
    write_waypoints(path, renumber([items[0], *items[2:]]))
    code, up = gcs("mission", "upload", str(path), "--url", url)
    assert code == 0, up
    code, run = gcs("mission", "start", "--url", url, "--timeout", "60")
    assert code == 1 and "MISSION_START refused" in run["error"] and "Missing Takeoff Cmd" in run["error"], run
    client = VehicleClient(url, timeout_s=20.0).connect()  # a fresh link: nothing stale queued on it
    try:
        # start disarms what it armed (and the fresh link's first landed report may come after its first HEARTBEAT)
        st = client.wait(lambda s: not s.armed and s.landed != "UNDEFINED", 5.0, "disarmed again")
    finally:
        client.close()
    assert st.landed == "ON_GROUND"


def test_analyze_reports_each_item(shared_vehicle, capsys, flown):
    for name in FLIGHTS:  # those the tests before this one did not fly (run alone, or after a failure)
        flown.get(name)
    runs = sorted(flown.done.items(), key=lambda nr: nr[1]["started_at_s"])
    shared_vehicle.client.catch_up(wall_s=10.0)  # idle while the tools flew: read what queued up on its link first
    acc = shared_vehicle.client.param_get("WP_ALT_ACC")
    (tlog,) = shared_vehicle.tlogs()
    shared_vehicle.restart()  # the autopilot closes that tlog; the vehicle is back for the tests after this one
    code, rep = gcs("analyze", str(tlog))
    assert code == 0, rep
    rows = rep["mission"]["reached"]
    assert rep["mission"]["transfers"] >= len(FLIGHTS)
    starts = [run["started_at_s"] for _n, run in runs] + [math.inf]
    for k, (name, run) in enumerate(runs):  # each flight's events in the tlog, as the command saw them
        seqs = [r["seq"] for r in rows if starts[k] <= r["reached_at_s"] < min(starts[k + 1], run["ended_at_s"] + 1.0)]
        assert seqs == [r["seq"] for r in run["reached"]], f"{name}: the tlog has {seqs}"
    for r in rows:
        assert r["target_from"] in ("item", "none"), r  # none: DO_JUMP, no altitude
        if r["target_from"] == "item":
            assert r["est_interp_m"] == 0.0, f"item {r['seq']}: no estimate in the tick it was reached"
            assert abs(r["est_err_m"]) <= acc + 1e-6, f"item {r['seq']} reached {r['est_err_m']:+.3f} m off"
        if r["hold_asked_s"]:
            assert abs(r["hold_s"] - r["hold_asked_s"]) <= TICK_S + 1e-6, f"item {r['seq']}: {r}"
    capsys.readouterr()
    assert cli.main(["analyze", str(tlog)]) == 0
    text = capsys.readouterr().out
    assert "mission items reached" in text and "NAV_LOITER_TIME" in text and "NAV_LOITER_TO_ALT" in text
    print("\n" + text)


def test_demo_flies_a_mission_file(tmp_path):
    """``vtol-gcs demo --mission FILE`` on its own vehicle: uploaded, flown, the mission's criteria met, and the
    per-item table in its summary."""
    out_dir = tmp_path / "demo"
    cmd = [sys.executable, "-m", "gcs_scripts", "demo", "--mission", str(EXAMPLES / "loiter_to_alt.waypoints")]
    cmd += ["--out", str(out_dir), "--speed", "0", "--timeout", "200", "--json"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=240, stdin=subprocess.DEVNULL)
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert p.returncode == 0 and out["passed"], (out.get("error"), p.stderr[-2000:])
    names = {c["name"] for c in out["checks"]}
    assert {"item1_est_err_m", "item2_est_err_m", "item3_hold_s", "landed_disarmed"} <= names
    assert [r["seq"] for r in out["metrics"]["mission"]["reached"]][:3] == [1, 2, 3]
    assert (out_dir / "flight.png").is_file() and (out_dir / "flight.tlog").is_file()
