"""Issue 22 in SITL: the IMU rides every sensor frame (HIL_SENSOR) to the autopilot, none with ``--no-imu``, and an
accelerometer failure injected at the autopilot reaches the sim's sensor (HIL_SENSOR's accelerometer bits clear).

The autopilot's tlog holds every message of every sensor frame it took in (tick.py writes a fresh frame's messages
as received), so it shows what reached the autopilot's frame, tick by tick."""

import math

import pytest

from autopilot.wire.instance import SIM_SYSID
from gcs_scripts import tlogframes

pytestmark = pytest.mark.sitl

INJECT = 420  # MAV_CMD_INJECT_FAILURE
ACCEL, OFF = 1, 1  # FAILURE_UNIT_SENSOR_ACCEL, FAILURE_TYPE_OFF
PERIOD_US = 10_000  # the default 100 Hz


def received(v, kinds=("HIL_SENSOR", "SCALED_PRESSURE")):
    """The sim's messages in the autopilot's tlog (the vehicle stopped first: that closes it): {type: [messages]}.
    The tlog also holds what the autopilot sent its ground stations (its own SCALED_PRESSURE among them)."""
    v.proc.stop()
    out: dict = {k: [] for k in kinds}
    for m in tlogframes.messages(v.tlogs()[-1], kinds):
        if m.get_srcSystem() == SIM_SYSID:
            out[m.get_type()].append(m)
    return out


def test_the_autopilot_gets_the_imu_every_tick_and_an_injected_accelerometer_off_reaches_the_sim(sitl_factory):
    v = sitl_factory()
    c = v.client
    c.param_set("SIM_FAIL_EN", 1)
    c.wait(lambda s: s.time_s >= 3.0, vehicle_s=10.0, what="3 s of sim time")
    c.command(INJECT, ACCEL, OFF, 0)
    t0 = c.state.time_s
    c.wait(lambda s: s.time_s >= t0 + 2.0, vehicle_s=5.0, what="2 s with the accelerometer off")
    sim_log = v.proc.tail("sim", 40)
    got = received(v)
    imu, baro = got["HIL_SENSOR"], got["SCALED_PRESSURE"]
    assert len(imu) == len(baro) > 400  # one HIL_SENSOR in every frame the autopilot took
    times = [m.time_usec for m in imu]
    assert [b - a for a, b in zip(times, times[1:])] == [PERIOD_US] * (len(times) - 1)  # every tick, none lost
    assert [m.time_usec // 1000 for m in imu] == [m.time_boot_ms for m in baro]  # each with its own frame
    before = [m for m in imu if m.time_usec < 2_000_000]
    assert before and all(m.fields_updated == 0b111111111 for m in before)
    assert sum(m.zacc for m in before) / len(before) == pytest.approx(-9.81, abs=0.01)  # at rest on the ground
    off = [m for m in imu if m.fields_updated == 0b111111000]
    assert len(off) >= 150, "the accelerometer's bits clear for the rest of the run"
    assert off[-1] is imu[-1] and all(math.isnan(m.zacc) and math.isfinite(m.zgyro) for m in off)
    assert "failure unit 1 OFF" in sim_log


def test_no_imu_sends_no_hil_sensor(sitl_factory):
    v = sitl_factory(sim_args=["--no-imu"])
    v.client.wait(lambda s: s.time_s >= 2.0, vehicle_s=10.0, what="2 s of sim time")
    got = received(v)
    assert len(got["SCALED_PRESSURE"]) > 150 and got["HIL_SENSOR"] == []
