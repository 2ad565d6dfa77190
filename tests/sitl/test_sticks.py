"""Issue 21: the throttle stick with real processes. MANUAL_CONTROL and RC_CHANNELS_OVERRIDE from the client move
the vehicle in ALT_HOLD and LOITER as ArduCopter's stick does (centre holds, full up climbs at PILOT_SPEED_UP, full
down descends at PILOT_SPEED_DN, centre stops the climb), and the stream lost for RC_OVERRIDE_TIME gives
FS_THR_ENABLE's action.

The figures are judged after the flight, on vehicle time: when each stick arrived is in the autopilot's .tlog (the
inbound router logs every message it receives, stamped with the vehicle time), the true trajectory in the sim's
truth file. The vehicle is paced at a few times real time, so a phase of a few vehicle seconds gets many sticks
(the client streams at 20 Hz of wall time) and the client's phases end close to where it meant them to."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from gcs_scripts import tlogframes

from .test_failsafes import climb_to

pytestmark = pytest.mark.sitl

SPEED = 4.0  # vehicle time per wall second
STREAM_WALL_S = 0.05  # the client's stick period (wall)
PILOT_SPEED_UP_CMS, PILOT_SPEED_DN_CMS = 250, 150
HOLD_TOL_M = 0.5


def manual_control(c, stick):
    """MANUAL_CONTROL with z = the throttle stick (0 ... 1000)."""
    c.conn.mav.manual_control_send(c.sysid, 0, 0, int(stick), 0, 0)


def rc_override(c, stick):
    """RC_CHANNELS_OVERRIDE with channel 3 = 1000 + stick µs, the others left alone (UINT16_MAX)."""
    chans = [65535] * 8
    chans[2] = 1000 + int(stick)
    c.conn.mav.rc_channels_override_send(c.sysid, c.compid, *chans)


def hold_stick(c, send, stick, vehicle_s):
    """Stream ``stick`` for ``vehicle_s`` of vehicle time."""
    c.catch_up()
    end = c.state.time_s + vehicle_s
    while c.state.time_s < end:
        send(c, stick)
        c.pump(STREAM_WALL_S)


def stick_changes(tlog):
    """(vehicle time s, stick) each time the stick the autopilot received changed, from its .tlog."""
    offsets, changes, last = [], [], None
    for m in tlogframes.messages(tlog, ["MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE", "GLOBAL_POSITION_INT"]):
        if m.get_type() == "GLOBAL_POSITION_INT":
            offsets.append(m._timestamp - m.time_boot_ms / 1000.0)
            continue
        stick = m.z if m.get_type() == "MANUAL_CONTROL" else m.chan3_raw - 1000
        if (m.get_type(), stick) != last:
            changes.append((m._timestamp, stick))
            last = (m.get_type(), stick)
    offset = float(np.median(offsets))
    return [(t - offset, stick) for t, stick in changes]


def truth(v):
    v.stop_sim(kill=False)  # the sim writes its truth buffered: closed first
    with open(v.truth_csv) as fh:
        rows = [(float(r["time_s"]), float(r["alt_m"]), float(r["climb_mps"])) for r in csv.DictReader(fh)]
    return np.array(rows).T


def phases(v):
    """The flight cut at each stick change: [(stick, t, alt, climb) of each phase]."""
    v.proc.stop()
    changes = stick_changes(v.tlogs()[-1])
    t, alt, climb = truth(v)
    out = []
    for (t0, stick), (t1, _) in zip(changes, changes[1:] + [(t[-1], None)]):
        k = (t >= t0) & (t < t1)
        out.append((stick, t[k], alt[k], climb[k]))
    return out


def fly_the_sticks(c, send):
    hold_stick(c, send, 500, 6.5)  # centre
    hold_stick(c, send, 1000, 5.0)  # full up
    hold_stick(c, send, 500, 3.0)  # centre again
    hold_stick(c, send, 0, 5.0)  # full down
    hold_stick(c, send, 500, 2.0)


def judge(flight):
    """The figures of one flight's phases (centre, up, centre, down, centre): hold error, climb rates, stop time."""
    (_, t_c, alt_c, _), (_, t_up, alt_up, _), (_, t_s, _, climb_s), (_, t_dn, alt_dn, _) = flight[:4]
    first_6s = t_c < t_c[0] + 6.0
    hold_err_m = float(np.ptp(alt_c[first_6s]))
    assert t_c[-1] - t_c[0] >= 6.0 - 0.05 and hold_err_m < HOLD_TOL_M
    late_up, late_dn = t_up > t_up[0] + 1.5, t_dn > t_dn[0] + 1.5  # past the acceleration to the rate
    up_mps = float(np.polyfit(t_up[late_up], alt_up[late_up], 1)[0])
    dn_mps = float(np.polyfit(t_dn[late_dn], alt_dn[late_dn], 1)[0])
    assert up_mps == pytest.approx(PILOT_SPEED_UP_CMS / 100.0, rel=0.1)
    assert dn_mps == pytest.approx(-PILOT_SPEED_DN_CMS / 100.0, rel=0.1)
    stopped = t_s[np.abs(climb_s) < 0.1 * PILOT_SPEED_UP_CMS / 100.0]
    stop_s = float(stopped[0] - t_s[0])
    assert stop_s <= 1.0
    still = t_s[np.abs(climb_s) < 0.05]
    print(f"hold error {hold_err_m:.3f} m, up {up_mps:.3f} m/s, down {dn_mps:.3f} m/s, stop {stop_s:.2f} s "
          f"(under 0.05 m/s after {still[0] - t_s[0]:.2f} s)")  # fmt: skip
    return hold_err_m, up_mps, dn_mps, stop_s


@pytest.mark.parametrize("mode, send", [("ALT_HOLD", manual_control), ("ALT_HOLD", rc_override),
                                        ("LOITER", manual_control)])  # fmt: skip
def test_the_stick_moves_the_vehicle(sitl_factory, mode, send):
    v = sitl_factory(speed=SPEED)
    c = v.client
    c.param_set("PILOT_SPEED_UP", PILOT_SPEED_UP_CMS)
    c.param_set("PILOT_SPEED_DN", PILOT_SPEED_DN_CMS)
    climb_to(c, 15.0)
    c.set_mode(mode)
    fly_the_sticks(c, send)
    assert c.state.mode == mode
    judge(phases(v))


def test_the_stick_lost_for_rc_override_time_gives_fs_thr_enables_action(sitl_factory):
    v = sitl_factory(speed=SPEED)
    c = v.client
    c.param_set("RC_OVERRIDE_TIME", 1.0)
    c.param_set("FS_THR_ENABLE", 3)  # ArduCopter's "always Land"
    climb_to(c, 8.0)
    c.set_mode("LOITER")
    hold_stick(c, manual_control, 700, 2.0)
    c.wait(lambda s: s.mode == "LAND", vehicle_s=1e9, what="LAND after the stick's loss", wall_s=10.0)
    assert c.state.system_status == 5  # MAV_STATE_CRITICAL while the failsafe is active
    c.wait_landed(vehicle_s=60.0)
    assert "Radio Failsafe: LAND" in c.state.texts  # over TCP in lockstep the client misses no message


def test_vtol_gcs_stick_climbs_the_vehicle_and_releases_the_stick(sitl_factory):
    """``vtol-gcs stick --throttle 1 --for 4`` as a subprocess on the vehicle's second endpoint: the vehicle climbs at
    about PILOT_SPEED_UP, and the released stick starts no failsafe."""
    v = sitl_factory(speed=SPEED)
    c = v.client
    c.param_set("RC_OVERRIDE_TIME", 1.0)
    climb_to(c, 6.0)
    cmd = [sys.executable, "-m", "gcs_scripts", "stick", "--url", f"udpin:127.0.0.1:{v.proc.ports['mavsdk']}",
           "--mode", "ALT_HOLD", "--throttle", "1", "--for", "4", "--json"]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    out = json.loads(p.stdout)
    assert p.returncode == 0 and out["ok"], (out, p.stderr)
    assert out["vehicle_s"] >= 4.0 and out["sent"] > 10
    assert out["end_alt_m"] - out["start_alt_m"] > 0.6 * 2.5 * 4.0  # 2.5 m/s after a 1 s ramp
    c.catch_up()
    alt = c.state.alt_m
    c.pump(2.0)  # more than RC_OVERRIDE_TIME of wall time after the release
    c.wait_altitude(alt, 1.5, 3.0, vehicle_s=20.0)  # holds (the climb's stop is within the tolerance)
    assert c.state.mode == "ALT_HOLD" and not any("Radio Failsafe" in t for t in c.state.texts)
