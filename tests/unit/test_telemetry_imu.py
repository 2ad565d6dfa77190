"""The IMU's telemetry (autopilot/shell/telemetry_imu.py): RAW_IMU, SCALED_IMU and VIBRATION decoded by pymavlink,
vibration and clipping against an independent filter, SYS_STATUS' 3D_ACCEL/GYRO/MAG bits and the estimator flags
from constructed ImuHealth records, and the streams (REQUEST_DATA_STREAM, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from autopilot.core.records import ImuHealth, ImuSample
from autopilot.shell.streams import DATA_STREAM_GROUPS, DEFAULT_RATES_HZ
from autopilot.shell.telemetry import Snapshot
from autopilot.shell.telemetry_imu import MAX_PENDING, ImuMonitor
from autopilot.wire.dialect import MAV, codec

from .shell_rig import ACCEPTED, DENIED, RATE_HZ, Rig, of_type

pytestmark = pytest.mark.unit

G0 = 9.80665  # standard gravity: MAVLink's and ArduPilot's milli-g
ALL_FIELDS = 0b111_111_111
ACCEL, GYRO, MAG = (
    MAV.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    MAV.MAV_SYS_STATUS_SENSOR_3D_GYRO,
    MAV.MAV_SYS_STATUS_SENSOR_3D_MAG,
)
IMU_BITS = ACCEL | GYRO | MAG
HEALTHY = ImuHealth(True, True, True, True, True, True, True, 0.02)


def sample(t, acc=(0.0, 0.0, -9.81), gyro=(0.0, 0.0, 0.0), mag=(0.21, 0.0, 0.43), fields=ALL_FIELDS) -> ImuSample:
    return ImuSample(t, *acc, *gyro, *mag, fields)


def decode(rig, name, snap=None):
    """Message ``name`` as the downlink frames it, parsed by pymavlink (None: not built)."""
    buf = rig.downlink.frame(name, snap or rig.snapshot())
    return None if buf is None else codec(0).decode(bytearray(buf))


def with_imu(rig, health: ImuHealth) -> Snapshot:
    """The rig's snapshot with the core's IMU judgement replaced (the filter's part decides it in the vehicle)."""
    snap = rig.snapshot()
    out = snap.out
    return snap._replace(out=out._replace(status=out.status._replace(imu=health)))


# -- the messages ----------------------------------------------------------------------------------------------
def test_raw_imu_and_scaled_imu_in_ardupilots_units():
    rig = Rig()
    rig.run_for(1.0)
    rig.downlink.builder.imu_monitor.observe(sample(1.0, (0.5, -0.25, -9.81), (0.01, -0.02, 0.5), (0.2, -0.05, 0.45)))
    raw = decode(rig, "RAW_IMU")
    # milli-g of standard gravity, mrad/s, milligauss; body FRD as HIL_SENSOR's.
    assert (raw.xacc, raw.yacc, raw.zacc) == (round(500 / G0), round(-250 / G0), round(-9810 / G0)) == (51, -25, -1000)
    assert (raw.xgyro, raw.ygyro, raw.zgyro) == (10, -20, 500)
    assert (raw.xmag, raw.ymag, raw.zmag) == (200, -50, 450)
    assert (raw.id, raw.temperature) == (0, 0)  # the first IMU; no temperature (0: not provided)
    assert raw.time_usec == round(rig.core.time_s * 1e6)
    scaled = decode(rig, "SCALED_IMU")
    names = ("xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "xmag", "ymag", "zmag")
    assert [getattr(scaled, f) for f in names] == [51, -25, -1000, 10, -20, 500, 200, -50, 450]
    assert scaled.time_boot_ms == round(rig.core.time_s * 1000)


def test_a_report_updates_only_the_sensors_it_names():
    monitor = ImuMonitor()
    monitor.observe(sample(0.00, (1.0, 2.0, -9.0), (0.1, 0.2, 0.3), (0.4, 0.5, 0.6)))
    monitor.observe(sample(0.01, (1.5, 2.5, -9.5), (9.0, 9.0, 9.0), (9.0, 9.0, 9.0), fields=0b111))  # accel only
    monitor.observe(sample(0.02, (7.0, 7.0, 7.0), (0.7, 0.8, 0.9), (7.0, 7.0, 7.0), fields=0b111 << 3))  # gyro only
    st = monitor.state()
    assert st.accel_mps2 == (1.5, 2.5, -9.5) and st.gyro_rps == (0.7, 0.8, 0.9) and st.mag_gauss == (0.4, 0.5, 0.6)
    assert st.time_s == 0.02 and st.rate_hz == pytest.approx(100.0)


def test_nothing_is_sent_before_an_imu_is_heard():
    rig = Rig()
    rig.run_for(1.0)
    assert [decode(rig, name) for name in ("RAW_IMU", "SCALED_IMU", "VIBRATION")] == [None, None, None]
    st = decode(rig, "SYS_STATUS")
    bits = st.onboard_control_sensors_present | st.onboard_control_sensors_enabled | st.onboard_control_sensors_health
    assert not bits & IMU_BITS
    got = rig.command_long(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_VIBRATION)
    assert [(m.command, m.result) for m in of_type(got, "COMMAND_ACK")] == [(MAV.MAV_CMD_REQUEST_MESSAGE, DENIED)]


def test_a_held_report_is_folded_in_once():
    """Realtime holds the last frame over skipped ticks: the same report seen again is not a new sample."""
    once, twice = ImuMonitor(), ImuMonitor()
    for k in range(200):
        s = sample(k * 0.01, (0.0, 0.0, -9.81 + (3.0 if k % 2 else -3.0)))
        once.observe(s)
        twice.observe(s)
        twice.observe(s)
    assert once.state() == twice.state()


# -- vibration and clipping -------------------------------------------------------------------------------------
def reference_vibration(x: np.ndarray, dt_s: float) -> float:
    """ArduPilot's vibration level of one axis after the samples ``x`` at a fixed ``dt_s``: the 5 Hz first-order
    floor (starting at the first sample), the squared difference low-passed at 2 Hz, its square root."""
    a = dt_s / (dt_s + 1.0 / (2 * math.pi * 5.0))
    b = dt_s / (dt_s + 1.0 / (2 * math.pi * 2.0))
    floor, _ = lfilter([a], [1.0, a - 1.0], x[1:], zi=[(1.0 - a) * x[0]])
    sq, _ = lfilter([b], [1.0, b - 1.0], (x[1:] - floor) ** 2, zi=[0.0])
    return math.sqrt(sq[-1])


def test_vibration_is_ardupilots_filtered_rms_above_the_floor():
    rate_hz, amp, freq_hz = 400.0, 2.0, 40.0
    t = np.arange(int(5 * rate_hz)) / rate_hz
    rng = np.random.default_rng(7)
    z = -9.81 + amp * np.sin(2 * math.pi * freq_hz * t)
    x = 0.05 * t  # a slow drift: below the floor's 5 Hz, not vibration
    y = 0.3 * rng.standard_normal(t.size)
    monitor = ImuMonitor()
    for k in range(t.size):
        monitor.observe(sample(float(t[k]), (float(x[k]), float(y[k]), float(z[k]))))
    vx, vy, vz = monitor.state().vibe_mps2
    for got, axis in ((vx, x), (vy, y), (vz, z)):
        assert got == pytest.approx(reference_vibration(axis, 1.0 / rate_hz), rel=1e-9, abs=1e-12)
    # What it means: the 40 Hz sine's RMS (amp / sqrt 2) through the floor's high-pass, 1 - a / (1 - (1 - a) z^-1)
    # at the sine's frequency (about 0.96 here; 40 / hypot(40, 5) = 0.99 for the continuous filter).
    a = (1 / rate_hz) / (1 / rate_hz + 1 / (2 * math.pi * 5.0))
    z1 = np.exp(-2j * math.pi * freq_hz / rate_hz)
    assert vz == pytest.approx(amp / math.sqrt(2) * abs(1 - a / (1 - (1 - a) * z1)), rel=0.01)
    assert vx < 0.01 and 0.25 < vy < 0.35


def test_clipping_counts_samples_at_the_range_limit():
    monitor = ImuMonitor()
    zs = [-9.81, -15.0 * G0, -16.0 * G0, -16.0 * G0, 16.0 * G0, -9.81, -15.4 * G0]  # a 16 g range clips at 16 g
    for k, z in enumerate(zs):
        monitor.observe(sample(k * 0.01, (0.0, 0.0, z)))
    assert monitor.state().clips == 3
    monitor.observe(sample(0.5, (16.0 * G0, 0.0, -9.81)))  # any axis
    assert monitor.state().clips == 4
    rig = Rig()
    rig.run_for(0.5)
    vib = decode_with(rig, monitor, "VIBRATION")
    assert (vib.clipping_0, vib.clipping_1, vib.clipping_2) == (4, 0, 0)
    assert vib.vibration_z > 0.0 and vib.time_usec == round(rig.core.time_s * 1e6)


def decode_with(rig, monitor: ImuMonitor, name: str):
    from autopilot.shell.telemetry import Builder

    cls, fields = Builder(1, imu_monitor=monitor).fields(name, rig.snapshot())
    return codec(0).decode(bytearray(cls(*fields).pack(codec(1))))


def test_nan_values_of_a_sensor_that_did_not_publish_never_reach_the_wire():
    monitor = ImuMonitor()
    nan3 = (math.nan, math.nan, math.nan)
    monitor.observe(sample(0.0, (0.0, 0.0, -9.81), nan3, nan3, fields=0b111))
    rig = Rig()
    raw = decode_with(rig, monitor, "RAW_IMU")
    assert (raw.zacc, raw.xgyro, raw.zmag) == (-1000, 0, 0)
    assert all(math.isfinite(v) for v in monitor.state().vibe_mps2)


# -- SYS_STATUS and the estimator reports -----------------------------------------------------------------------
def bits(msg) -> tuple:
    return tuple(getattr(msg, f"onboard_control_sensors_{w}") & IMU_BITS for w in ("present", "enabled", "health"))


@pytest.mark.parametrize(
    "health, present, healthy",
    [
        (HEALTHY, IMU_BITS, IMU_BITS),
        (HEALTHY._replace(accel_healthy=False), IMU_BITS, GYRO | MAG),
        (HEALTHY._replace(mag_present=False, mag_healthy=False), ACCEL | GYRO, ACCEL | GYRO),
        (ImuHealth(), 0, 0),
    ],
)
def test_sys_status_imu_bits_from_the_cores_judgement(health, present, healthy):
    rig = Rig()
    rig.run_for(1.0)
    st = decode(rig, "SYS_STATUS", with_imu(rig, health))
    assert bits(st) == (present, present, healthy)
    # MAVSDK (telemetry_impl.cpp process_sys_status): a calibration is OK when its bit is present and healthy.
    for bit, ok in ((GYRO, health.gyro_healthy), (ACCEL, health.accel_healthy), (MAG, health.mag_healthy)):
        assert bool(st.onboard_control_sensors_present & bit and st.onboard_control_sensors_health & bit) == (
            ok and bool(present & bit)
        )
    # QGroundControl (Vehicle::_handleSysStatus): unhealthy = enabled & ~health; its Sensors check reads these bits.
    unhealthy = st.onboard_control_sensors_enabled & ~st.onboard_control_sensors_health
    assert unhealthy & IMU_BITS == present & ~healthy


def test_estimator_reports_carry_the_accelerometer():
    rig = Rig()
    rig.run_for(3.0)
    ekf = decode(rig, "EKF_STATUS_REPORT", with_imu(rig, HEALTHY))
    est = decode(rig, "ESTIMATOR_STATUS", with_imu(rig, HEALTHY))
    assert ekf.flags & MAV.EKF_ATTITUDE and est.flags & MAV.ESTIMATOR_ATTITUDE
    assert not est.flags & MAV.ESTIMATOR_ACCEL_ERROR
    bad = HEALTHY._replace(accel_healthy=False, predicting_from_imu=False)
    ekf = decode(rig, "EKF_STATUS_REPORT", with_imu(rig, bad))
    est = decode(rig, "ESTIMATOR_STATUS", with_imu(rig, bad))
    assert not ekf.flags & MAV.EKF_ATTITUDE and not est.flags & MAV.ESTIMATOR_ATTITUDE
    assert est.flags & MAV.ESTIMATOR_ACCEL_ERROR
    none = decode(rig, "ESTIMATOR_STATUS", with_imu(rig, ImuHealth()))
    assert not none.flags & (MAV.ESTIMATOR_ATTITUDE | MAV.ESTIMATOR_ACCEL_ERROR)
    assert none.flags & MAV.ESTIMATOR_VELOCITY_VERT  # the altitude's flags unchanged


# -- streams -----------------------------------------------------------------------------------------------------
def feed_and_stream(rig, seconds: float, name: str) -> tuple[int, ...]:
    """Like Rig.streamed, with an IMU report each tick (as the vehicle's telemetry task feeds it)."""
    for link in rig.links:
        link.take()
    monitor = rig.downlink.builder.imu_monitor
    for _ in range(int(round(seconds * RATE_HZ))):
        t = rig.downlink_k / RATE_HZ
        monitor.observe(sample(t))
        rig.downlink.run(t)
        rig.downlink_k += 1
    return tuple(len(of_type(link.take(), name)) for link in rig.links)


def test_streams_as_ardupilot_groups_them():
    assert "RAW_IMU" in DATA_STREAM_GROUPS[MAV.MAV_DATA_STREAM_RAW_SENSORS]
    assert "VIBRATION" in DATA_STREAM_GROUPS[MAV.MAV_DATA_STREAM_EXTRA3]
    assert DEFAULT_RATES_HZ["RAW_IMU"] == DEFAULT_RATES_HZ["SCALED_PRESSURE"]  # one stream, one rate
    assert DEFAULT_RATES_HZ["VIBRATION"] == DEFAULT_RATES_HZ["EKF_STATUS_REPORT"]
    rig = Rig()
    assert feed_and_stream(rig, 2.0, "RAW_IMU") == (8, 8)
    assert feed_and_stream(rig, 2.0, "VIBRATION") == (2, 2)
    assert feed_and_stream(rig, 2.0, "SCALED_IMU") == (0, 0)  # on request only
    rig.send(rig.gcs_mav.request_data_stream_encode(1, 1, MAV.MAV_DATA_STREAM_RAW_SENSORS, 10, 1))
    assert feed_and_stream(rig, 2.0, "RAW_IMU") == (20, 8)


def test_set_message_interval_and_request_message():
    rig = Rig()
    got = rig.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_SCALED_IMU, 100_000)
    assert [m.result for m in of_type(got, "COMMAND_ACK")] == [ACCEPTED]
    assert feed_and_stream(rig, 1.0, "SCALED_IMU") == (10, 0)
    got = rig.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_VIBRATION, -1)
    assert [m.result for m in of_type(got, "COMMAND_ACK")] == [ACCEPTED]
    assert feed_and_stream(rig, 2.0, "VIBRATION") == (0, 2)
    got = rig.command_long(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_VIBRATION)
    assert [(m.command, m.result) for m in of_type(got, "COMMAND_ACK")] == [(MAV.MAV_CMD_REQUEST_MESSAGE, ACCEPTED)]
    assert len(of_type(got, "VIBRATION")) == 1


def test_state_follows_every_report_however_it_is_asked_for():
    """A long queue is folded in on arrival and the next state() says so; asking twice gives the same state."""
    monitor = ImuMonitor()
    monitor.observe(sample(0.0, (0.0, 0.0, -9.0)))
    assert monitor.state().accel_mps2 == (0.0, 0.0, -9.0)
    for k in range(1, MAX_PENDING + 1):  # the queue's length: folded in by observe itself, nothing left queued
        monitor.observe(sample(k * 0.01, (0.0, 0.0, -9.0 - k * 0.001)))
    st = monitor.state()
    assert st.accel_mps2 == (0.0, 0.0, -9.0 - MAX_PENDING * 0.001) and st.time_s == MAX_PENDING * 0.01
    assert monitor.state() is st
