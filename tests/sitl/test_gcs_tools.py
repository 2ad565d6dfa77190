"""Issue 5: every ``vtol-gcs`` command as a subprocess with ``--json`` against a real vehicle (``sitl`` fixture).

The fixture's own client listens on the vehicle's UDP GCS port, so the command under test listens on the
vehicle's second UDP endpoint (the MAVSDK port, 14540+i); one test also uses the vehicle's TCP server. Each
test reads the one JSON object on stdout and the exit code, and checks the effect on the vehicle with the
fixture's client (waits on vehicle time, with timeouts).
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs_scripts.errors import CommandError

pytestmark = pytest.mark.sitl

WALL_S = 240.0  # generous: two cores shared with other test runs


def gcs(*args: str, how: str = "package", wall_s: float = WALL_S, json_out: bool = True):
    """Run one command; returns (exit code, the JSON object or stdout text, stderr, wall seconds)."""
    if how == "script":
        cmd = [str(Path(sys.executable).parent / "vtol-gcs"), *args]
    elif how == "module":
        cmd = [sys.executable, "-m", f"gcs_scripts.commands.{args[0]}", *args[1:]]
    else:
        cmd = [sys.executable, "-m", "gcs_scripts", *args]
    if json_out:
        cmd.append("--json")
    t0 = time.monotonic()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=wall_s, stdin=subprocess.DEVNULL)
    elapsed = time.monotonic() - t0
    if not json_out:
        return p.returncode, p.stdout, p.stderr, elapsed
    lines = p.stdout.strip().splitlines()
    assert len(lines) == 1, f"expected exactly one JSON line on stdout, got {p.stdout!r}; stderr {p.stderr!r}"
    obj = json.loads(lines[0])
    assert obj["exit_code"] == p.returncode and obj["ok"] == (p.returncode == 0), obj
    return p.returncode, obj, p.stderr, elapsed


def url(sitl) -> str:
    """The vehicle's MAVSDK UDP endpoint, for the command under test (the fixture's client holds the GCS port)."""
    return f"udpin:127.0.0.1:{sitl.proc.ports['mavsdk']}"


def fly_to(client, alt_m: float) -> None:
    client.wait_ready(vehicle_s=20.0)
    for attempt in range(3):
        client.arm()
        try:
            client.takeoff(alt_m)
            break
        except CommandError as exc:
            # At full lockstep speed DISARM_DELAY (10 vehicle s) can pass between the arm's ACK and the takeoff
            # under load, and ArduCopter's auto-disarm is right to disarm: arm again. Anything else is a failure.
            if "Auto-disarm" not in str(exc) or attempt == 2:
                raise
    client.wait_altitude(alt_m, 0.3, 1.0, vehicle_s=40.0, truth=True)


def land_and_stop(sitl) -> Path:
    """Land with the fixture's client, stop the autopilot (its tlog closes) and return the tlog."""
    sitl.client.land()
    sitl.client.wait_landed(vehicle_s=80.0)
    sitl.stop_autopilot(kill=False)
    logs = sitl.tlogs()
    assert logs, "the autopilot wrote no tlog"
    return logs[-1]


# -- takeoff, goto, land ------------------------------------------------------------------------------------
def test_takeoff_arms_climbs_and_holds(sitl):
    # Over the vehicle's TCP server, by the console script.
    rc, out, err, _ = gcs(
        "takeoff", "--alt", "5", "--hold", "2", "--url", sitl.urls["tcp"], "--timeout", "120", how="script"
    )
    assert rc == 0, err
    assert out["target_alt_m"] == 5.0 and abs(out["alt_m"] - 5.0) <= 0.3 and out["armed"]
    assert out["landed"] in ("IN_AIR", "TAKEOFF") and out["reached_after_s"] > 0
    sitl.client.catch_up()  # read what queued up on the fixture's link while the command flew
    held = sitl.client.wait_altitude(5.0, 0.3, 2.0, vehicle_s=20.0, truth=True)  # the vehicle really is there
    assert held.armed
    # A second takeoff in the air is refused with a reason, not retried blindly.
    rc, out, _, _ = gcs("takeoff", "--alt", "8", "--url", url(sitl), "--timeout", "60", how="module")
    assert rc == 1 and "already flying" in out["error"]


def test_goto_changes_altitude_in_flight_and_refuses_on_the_ground(sitl):
    rc, out, _, _ = gcs("goto", "--alt", "5", "--url", url(sitl), "--timeout", "60")
    assert rc == 1 and "not flying" in out["error"]
    fly_to(sitl.client, 3.0)
    rc, out, err, _ = gcs("goto", "--alt", "6", "--hold", "2", "--url", url(sitl), "--timeout", "120", how="module")
    assert rc == 0, err
    assert abs(out["alt_m"] - 6.0) <= 0.3 and abs(out["from_alt_m"] - 3.0) <= 0.3
    sitl.client.catch_up()
    sitl.client.wait_altitude(6.0, 0.3, 1.0, vehicle_s=20.0, truth=True)


def test_land_waits_until_landed_and_disarmed(sitl):
    fly_to(sitl.client, 3.0)
    rc, out, err, _ = gcs("land", "--url", url(sitl), "--timeout", "120")
    assert rc == 0, err
    assert out["landed"] == "ON_GROUND" and out["armed"] is False and not out["already_landed"]
    assert out["landed_after_s"] >= 3.0 / 0.5 * 0.8  # 3 m at LAND_SPEED 0.5 m/s cannot take much less than 6 s
    sitl.client.catch_up()
    s = sitl.client.wait_landed(vehicle_s=10.0)
    assert abs(s.true_alt_m) < 0.05
    rc, out, _, _ = gcs("land", "--url", url(sitl), "--timeout", "60", how="module")
    assert rc == 0 and out["already_landed"]


# -- param --------------------------------------------------------------------------------------------------
def test_param_get_set_list_save_load_on_the_ground(sitl, tmp_path):
    link = url(sitl)
    rc, out, _, _ = gcs("param", "get", "ALT_KP", "KF_R", "--url", link)
    assert rc == 0 and out["params"]["ALT_KP"] == pytest.approx(0.5) and out["params"]["KF_R"] == pytest.approx(0.01)
    rc, out, err, _ = gcs("param", "set", "ALT_KP", "0.6", "--url", link, how="module")
    assert rc == 0, err
    assert out["old"] == pytest.approx(0.5) and out["value"] == pytest.approx(0.6)
    sitl.client.catch_up()
    assert sitl.client.param_get("ALT_KP") == pytest.approx(0.6)
    # Out of range: the vehicle's echo keeps the old value and the command says why.
    rc, out, _, _ = gcs("param", "set", "ALT_KP", "99", "--url", link)
    assert rc == 1 and "outside" in out["error"]
    saved = tmp_path / "vehicle.parm"
    rc, out, _, _ = gcs("param", "save", str(saved), "--url", link)
    assert rc == 0 and out["count"] >= 20
    text = saved.read_text()
    assert "\nALT_KP 0.600000024\n" in text
    saved.write_text(text.replace("ALT_KP 0.600000024", "ALT_KP 0.7"))
    rc, out, err, _ = gcs("param", "load", str(saved), "--url", link)
    assert rc == 0, err
    assert list(out["changed"]) == ["ALT_KP"] and out["changed"]["ALT_KP"]["new"] == pytest.approx(0.7)
    assert out["unchanged"] == out_count_minus_one(text)
    rc, out, _, _ = gcs("param", "list", "ALT_K*", "--url", link)
    assert rc == 0 and set(out["params"]) == {"ALT_KP", "ALT_KI", "ALT_KD"}
    assert out["params"]["ALT_KP"] == pytest.approx(0.7)
    bad = tmp_path / "bad.parm"
    bad.write_text("NO_SUCH_PARAM 1\n")
    rc, out, _, _ = gcs("param", "load", str(bad), "--url", link)
    assert rc == 1 and "NO_SUCH_PARAM" in out["error"]


def out_count_minus_one(parm_text: str) -> int:
    return sum(1 for line in parm_text.splitlines() if line and not line.startswith("#")) - 1


def test_param_writes_refused_in_the_air_unless_forced(sitl, tmp_path):
    fly_to(sitl.client, 3.0)
    link = url(sitl)
    rc, out, err, _ = gcs("param", "set", "ALT_KP", "0.6", "--url", link)
    assert rc == 1 and out["in_air"] is True
    assert "in the air" in out["error"] and "--force" in out["error"]
    assert "in the air" in err  # the one-line message for people, on stderr
    parm = tmp_path / "p.parm"
    parm.write_text("ALT_KP 0.6\n")
    rc, out, _, _ = gcs("param", "load", str(parm), "--url", link)
    assert rc == 1 and "in the air" in out["error"]
    sitl.client.catch_up()
    assert sitl.client.param_get("ALT_KP") == pytest.approx(0.5)  # nothing was written
    rc, out, err, _ = gcs("param", "set", "ALT_KP", "0.6", "--force", "--url", link)
    assert rc == 0 and out["forced"] is True, err
    sitl.client.catch_up()
    assert sitl.client.param_get("ALT_KP") == pytest.approx(0.6)
    rc, out, _, _ = gcs("param", "get", "ALT_KP", "--url", link)  # reads are always fine
    assert rc == 0


# -- monitor ------------------------------------------------------------------------------------------------
def test_monitor_reports_mode_altitude_climb_thrust_and_estimator(sitl):
    fly_to(sitl.client, 4.0)
    rc, out, err, _ = gcs("monitor", "--duration", "2", "--rate", "5", "--url", url(sitl), "--timeout", "30")
    assert rc == 0, err
    rows = out["rows"]
    assert out["samples"] == len(rows) >= 10 and out["span_s"] >= 1.8
    times = [r["time_s"] for r in rows]
    assert times == sorted(times) and len(set(times)) == len(times)
    for r in rows:
        assert r["mode"] == "GUIDED" and r["armed"] and r["landed"] == "IN_AIR"
        assert abs(r["alt_m"] - 4.0) < 0.3 and abs(r["climb_mps"]) < 0.3
        assert 30 < r["thrust_pct"] < 90 and r["est_health"] == "OK"
    rc, text, err, _ = gcs("monitor", "--duration", "1", "--csv", "--url", url(sitl), "--timeout", "30", json_out=False)
    assert rc == 0, err
    lines = text.strip().splitlines()
    assert lines[0].startswith("time_s,mode,armed,landed,alt_m,climb_mps,thrust_pct,est_health")
    assert len(lines) >= 3 and all(",GUIDED,1,IN_AIR," in line for line in lines[1:])


# -- plot and analyze -----------------------------------------------------------------------------------------
def test_plot_draws_every_panel_from_a_flight_log(sitl, tmp_path):
    fly_to(sitl.client, 3.0)
    tlog = land_and_stop(sitl)
    png = tmp_path / "flight.png"
    rc, out, err, _ = gcs("plot", str(tlog), "--out", str(png))
    assert rc == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000
    panels = out["panels"]
    assert set(panels) == {"altitude", "climb", "thrust", "baro"}
    assert any("truth" in c for c in panels["altitude"]) and any("reference" in c for c in panels["altitude"])
    assert any("truth" in c for c in panels["climb"]) and any("estimate" in c for c in panels["climb"])
    assert panels["thrust"] == ["thrust", "u"]
    assert any("raw barometric" in c for c in panels["baro"])
    rc, out, _, _ = gcs("plot", str(tmp_path / "missing.tlog"))
    assert rc == 1 and "no such file" in out["error"]


def test_analyze_gives_numbers_consistent_with_the_flight(sitl):
    c = sitl.client
    fly_to(c, 10.0)
    c.wait_altitude(10.0, 0.2, 5.0, vehicle_s=30.0, truth=True)
    tlog = land_and_stop(sitl)
    rc, out, err, _ = gcs("analyze", str(tlog), "--check", "--min-hold", "4")
    assert rc == 0, err
    m = out["metrics"]
    assert m["source"] == "truth" and m["target_alt_m"] == 10.0
    assert m["overshoot_pct"] < 2.0
    assert 2.0 < m["rise_time_s"] < 8.0 and 3.0 < m["time_to_reach_s"] < 12.0  # 2.5 m/s climb limit, 10 m
    assert m["hold_s"] >= 4.0 and m["hold_rms_m"] < 0.1
    assert m["est_alt_rms_m"] < 0.1 and m["est_climb_rms_mps"] < 0.2
    assert 0.3 < m["touchdown_speed_mps"] < 0.8  # LAND_SPEED 0.5 m/s
    assert m["landed_disarmed"] is True and not m["thrust_saturated"]
    # The simulator's own float64 record of the same flight agrees with what the log says.
    rows = [line.split(",") for line in sitl.truth_csv.read_text().splitlines()[1:]]
    assert m["peak_alt_m"] == pytest.approx(max(float(r[1]) for r in rows), abs=1e-3)
    # Checks can fail: the same flight judged against a target it never flew to.
    rc, out, _, _ = gcs("analyze", str(tlog), "--check", "--target", "12")
    assert rc == 1 and "time_to_reach_s" in out["error"] and out["passed"] is False


# -- demo -----------------------------------------------------------------------------------------------------
def test_demo_flies_passes_and_analyze_reproduces_its_numbers(tmp_path):
    out_dir = tmp_path / "demo"
    rc, out, err, _ = gcs("demo", "--out", str(out_dir), "--speed", "10", "--timeout", "200", how="module")
    assert rc == 0 and out["passed"], err
    assert out["speed"] == 10.0
    for name in ("flight.tlog", "flight.png", "summary.json"):
        assert (out_dir / name).is_file(), name
    assert all(c["ok"] for c in out["checks"])
    assert out["metrics"]["target_alt_m"] == 10.0 and out["metrics"]["hold_s"] >= 4.5
    rc, again, err, _ = gcs("analyze", str(out_dir / "flight.tlog"), "--check", "--min-hold", "4.5", how="script")
    assert rc == 0, err
    assert again["metrics"] == out["metrics"] and again["checks"] == out["checks"]


# -- no vehicle, bad usage ------------------------------------------------------------------------------------
def _free_port(kind: int) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.parametrize(
    "command,transport",
    [
        (["takeoff"], "udpin"),
        (["land"], "udpin"),
        (["goto", "--alt", "3"], "udpin"),
        (["param", "get", "ALT_KP"], "udpin"),
        (["monitor", "--duration", "1"], "udpin"),
        (["takeoff"], "tcp"),
        (["param", "get", "ALT_KP"], "tcp"),
    ],
)
def test_no_vehicle_gives_a_clear_message_within_the_timeout(command, transport):
    port = _free_port(socket.SOCK_DGRAM if transport == "udpin" else socket.SOCK_STREAM)
    url = f"{transport}:127.0.0.1:{port}"
    rc, out, err, elapsed = gcs(*command, "--url", url, "--timeout", "1.5", wall_s=60.0)
    assert rc == 3 and "no vehicle" in out["error"] and url in out["error"]
    assert err.strip().splitlines()[-1].startswith(f"vtol-gcs {command[0]}: no vehicle")
    # The budget counts from the program's start; the slack is the interpreter's own start on a busy machine.
    assert elapsed < 1.5 + 2.0


def test_bad_usage_is_exit_2_with_one_json_object():
    rc, out, _, _ = gcs("takeoff", "--url", "serial0", "--timeout", "3", wall_s=60.0)
    assert rc == 2 and "--url" in out["error"]
    rc, out, err, _ = gcs("takeoff", "--alt", "high", wall_s=60.0)  # argparse's own errors keep the promise too
    assert rc == 2 and "--alt" in out["error"] and "usage:" in err
    rc, out, _, _ = gcs("param", "set", "ALT_KP", how="module", wall_s=60.0)
    assert rc == 2 and "VALUE" in out["error"]


# -- the ground-station rule ------------------------------------------------------------------------------------
def test_gcs_scripts_import_only_pymavlink_numpy_matplotlib_and_the_standard_library():
    import ast

    allowed = {"pymavlink", "numpy", "matplotlib"} | set(sys.stdlib_module_names)
    pkg = Path(__file__).resolve().parents[2] / "gcs_scripts"
    bad = []
    for path in sorted(pkg.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            else:
                continue
            bad += [f"{path.relative_to(pkg)}: {n}" for n in names if n.split(".")[0] not in allowed]
    assert not bad, bad
    # And at run time: the whole CLI loads without the autopilot or the simulator.
    code = "import sys, gcs_scripts.cli; print(sorted(m for m in ('autopilot', 'sim_bridge') if m in sys.modules))"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "[]", p.stdout + p.stderr
