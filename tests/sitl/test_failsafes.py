"""Issue 6: failsafes with real processes — GCS heartbeat loss, barometer loss and glitch."""

import csv

import pytest

pytestmark = pytest.mark.sitl


def climb_to(c, alt):
    c.wait_ready()
    c.arm()
    c.takeoff(alt)
    c.wait_altitude(alt, 0.3, 1.0, vehicle_s=40.0)


def truth(v):
    """The sim's true trajectory. The sim writes it buffered, so it is stopped first (SIGTERM: it closes the file):
    rows of the last second of sim time could otherwise still be in its buffer."""
    v.stop_sim(kill=False)
    with open(v.truth_csv) as fh:
        return [(float(r["time_s"]), float(r["alt_m"]), float(r["climb_mps"])) for r in csv.DictReader(fh)]


def sent_texts(v):
    """Every STATUSTEXT the autopilot sent, as the fixture's client received them: it reads the vehicle's TCP port,
    where in lockstep no message is lost (the clock waits for it)."""
    v.client.catch_up()
    return list(v.client.state.texts)


def test_gcs_loss_with_fs_land_lands_and_disarms(sitl):
    c = sitl.client
    c.param_set("FS_GCS_ENABLE", 5)  # ArduCopter's "Land"
    c.param_set("FS_GCS_TIMEOUT", 1)
    climb_to(c, 5.0)
    c._send_hb = False  # the ground station goes silent; we keep listening
    c.wait(lambda s: s.mode == "LAND", vehicle_s=1e9, what="LAND after GCS loss", wall_s=15.0)
    assert c.state.system_status == 5  # MAV_STATE_CRITICAL while the failsafe is active
    c.wait_landed(vehicle_s=60.0)
    assert "GCS lost: LAND" in sent_texts(sitl)


def test_gcs_loss_with_fs_rtl_returns_then_lands_and_disarms(sitl):
    c = sitl.client
    c.param_set("FS_GCS_ENABLE", 1)  # ArduCopter's "RTL"
    c.param_set("FS_GCS_TIMEOUT", 1)
    c.param_set("RTL_ALT", 800)  # cm: climb from 5 m to 8 m
    c.param_set("RTL_LOIT_TIME", 1000)  # ms
    climb_to(c, 5.0)
    c._send_hb = False
    c.wait(lambda s: s.mode == "RTL", vehicle_s=1e9, what="RTL after GCS loss", wall_s=15.0)
    assert c.state.system_status == 5  # MAV_STATE_CRITICAL while the failsafe is active
    c.wait(lambda s: s.alt_m > 7.7, vehicle_s=20.0, what="RTL's climb to RTL_ALT")
    st = c.wait_landed(vehicle_s=60.0)
    assert st.mode == "GUIDED"  # disarmed after the landing, back in the armable boot mode
    texts = sent_texts(sitl)
    assert "GCS lost: RTL" in texts and "RTL: landing" in texts


def test_gcs_loss_with_fs_off_keeps_holding(sitl):
    c = sitl.client
    c.param_set("FS_GCS_ENABLE", 0)
    c.param_set("FS_GCS_TIMEOUT", 1)
    climb_to(c, 5.0)
    c._send_hb = False
    c.pump(2.5)  # more than FS_GCS_TIMEOUT of wall time without a GCS heartbeat
    c.wait_altitude(5.0, 0.3, 5.0, vehicle_s=20.0, truth=True)
    assert c.state.mode == "GUIDED" and c.state.armed
    assert not any("GCS lost" in t for t in c.state.texts)


# The faults below are set for a sim time (25 s) that the vehicle must reach in the air: at full speed it gets
# there in a fraction of a wall second, less than a loaded machine may take to arm it and command the takeoff.
# Paced at 10x the client has seconds of wall time for that, whatever the machine's load.
FAULT_SPEED = 10.0


def test_baro_stops_in_flight_lands_softly(sitl_factory):
    v = sitl_factory(speed=FAULT_SPEED, sim_args=["--baro-fail-at", "25"])
    c = v.client
    climb_to(c, 8.0)
    assert c.state.time_s < 25.0
    c.wait(lambda s: any("Baro lost" in t for t in s.texts), vehicle_s=40.0, what="baro lost text")
    c.wait(lambda s: not s.armed, vehicle_s=90.0, what="disarm after the dead-reckoning descent")
    rows = truth(v)
    # Touchdown speed: the climb rate on the last sample before the vehicle rests on the ground.
    touch = next(i for i in range(1, len(rows)) if rows[i][1] == 0.0 and rows[i - 1][1] > 0.0 and rows[i][0] > 25)
    assert -rows[touch - 1][2] <= 1.0


def test_20m_baro_glitch_for_1s_moves_truth_less_than_half_a_metre(sitl_factory):
    v = sitl_factory(
        speed=FAULT_SPEED, sim_args=["--baro-glitch-at", "25", "--baro-glitch-m", "20", "--baro-glitch-for", "1"]
    )
    c = v.client
    climb_to(c, 10.0)
    c.wait(lambda s: s.time_s > 32.0, vehicle_s=40.0, what="past the glitch")
    rows = [r for r in truth(v) if 24.0 <= r[0] <= 32.0]
    assert rows and max(abs(r[1] - 10.0) for r in rows) < 0.5
