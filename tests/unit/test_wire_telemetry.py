"""The telemetry fast framer (WireSpec) against pymavlink, byte for byte, for every streamed message."""

import math
import os
import random
import socket

import pytest

os.environ.setdefault("MAVLINK20", "1")

from autopilot.core.flight import CoreInputs  # noqa: E402
from autopilot.core.records import ImuSample, RangeReading  # noqa: E402
from autopilot.shell.config import VehicleConfig  # noqa: E402
from autopilot.shell.streams import DEFAULT_RATES_HZ, LOG_STREAMS  # noqa: E402
from autopilot.shell.vehicle import Vehicle  # noqa: E402
from autopilot.wire.dialect import MAV, codec  # noqa: E402
from autopilot.wire.framing import WireSpec  # noqa: E402

pytestmark = pytest.mark.unit


@pytest.fixture
def vehicle(tmp_path):
    v = Vehicle(VehicleConfig(sysid=7, sim_port=9, gcs=[], log_dir=tmp_path / "logs", state_dir=tmp_path / "state"))
    yield v
    v.close()


def fly_a_little(v, ticks=300):
    """Baro zeroing and a few steps, so every message carries non-trivial values (estimate, terms, status, IMU)."""
    for k in range(ticks):
        t = k * 0.01
        v.simclock.time_s = t
        rng = RangeReading(0.1 + 0.001 * k, 0.05, 8.0) if k % 5 == 0 else None  # a rangefinder, for DISTANCE_SENSOR
        imu = ImuSample(t, 0.01 * k, -0.02, -9.81 + 0.001 * k, 0.001, -0.002, 0.003, 0.21, 0.0, 0.43, 0b111_111_111)
        v.core.step(CoreInputs(t, 1013.25 - 0.0001 * k, 15.0 + 0.001 * k, rng=rng, imu=imu), 0.01)
        v.services.downlink.builder.imu_monitor.observe(imu)  # as the vehicle's telemetry task does each tick
    assert v.core.outputs().est_status is not None


@pytest.mark.parametrize("name", sorted((set(DEFAULT_RATES_HZ) | set(LOG_STREAMS) | {"HEARTBEAT"}) - {"SIM_STATE"}))
def test_fast_frame_is_what_pymavlink_packs(vehicle, name):
    vehicle.services.downlink.builder.unix_time = lambda: 1_765_000_000.123456  # SYSTEM_TIME: one clock reading
    fly_a_little(vehicle)
    cls, fields = vehicle.services.downlink.builder.fields(name, vehicle.snapshot())
    assert len(fields) == len(cls.fieldnames)  # every field given, extensions included
    ref = codec(vehicle.sysid)
    for seq in (0, 41, 255):
        vehicle.mav.seq = seq
        ref.seq = seq
        buf = vehicle.services.downlink.frame(name, vehicle.snapshot())
        assert buf == cls(*fields).pack(ref)
        assert vehicle.mav.seq == (seq + 1) % 256
        msg = ref.decode(bytearray(buf))
        assert msg.get_type() == name and msg.get_srcSystem() == 7


def test_messages_with_texts_and_signed_frames_go_through_pymavlink(vehicle):
    assert WireSpec.of(MAV.MAVLink_statustext_message) is None  # char[50]
    assert WireSpec.of(MAV.MAVLink_home_position_message) is not None  # q[4]: a number array
    home = vehicle.services.downlink.frame("HOME_POSITION", vehicle.snapshot())
    assert codec(1).decode(bytearray(home)).q == [1.0, 0.0, 0.0, 0.0]
    vehicle.signing.set_key(bytes(range(32)))
    vehicle.signing.apply_outgoing(vehicle.mav)
    buf = vehicle.services.downlink.frame("LOCAL_POSITION_NED", vehicle.snapshot())
    assert buf[2] & MAV.MAVLINK_IFLAG_SIGNED and len(buf) == 12 + buf[1] + 13  # 13-byte signature


def test_wire_spec_on_edge_values():
    """Trailing-zero truncation, -0.0, NaN and the largest integers frame as pymavlink frames them."""
    cls = MAV.MAVLink_local_position_ned_message
    ref = codec(250, 1)
    spec = WireSpec.of(cls)
    for fields in [
        (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        (0, 0.0, 0.0, -0.0, 0.0, 0.0, 0.0),
        (4294967295, math.nan, math.inf, -math.inf, 1e38, -1e-38, 0.0),
        (1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
    ]:
        ref.seq = 3
        assert spec.frame(3, 250, 1, fields) == cls(*fields).pack(ref), fields


def test_every_message_with_number_arrays_frames_as_pymavlink_packs_it():
    """Each dialect message with an array and no text, its fields from a seeded generator (arrays given one item
    more than they hold, as pymavlink packs only the first n), framed by hand and by pymavlink."""
    rng = random.Random(3)
    limits = {"int8_t": 7, "int16_t": 15, "int32_t": 31, "int64_t": 63}
    unsigned = {"uint8_t": 8, "uint16_t": 16, "uint32_t": 32, "uint64_t": 64, "uint8_t_mavlink_version": 8}

    def value(kind: str) -> float | int:
        if kind in limits:
            return rng.randrange(-(2 ** limits[kind]), 2 ** limits[kind])
        if kind in unsigned:
            return rng.randrange(2 ** unsigned[kind])
        return rng.choice([0.0, -0.0, 1.5, -3.25e-7, 1e30, math.inf])

    classes = [c for c in MAV.mavlink_map.values() if any(c.array_lengths) and "char" not in c.fieldtypes]
    assert len(classes) > 40
    ref = codec(250, 1)
    for cls in classes:
        spec = WireSpec.of(cls)
        assert spec is not None, cls.name
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        for _ in range(3):
            fields = tuple(
                [value(t) for _ in range(lengths[n] + 1)] if lengths[n] else value(t)
                for n, t in zip(cls.fieldnames, cls.fieldtypes, strict=True)
            )
            ref.seq = 9
            assert spec.frame(9, 250, 1, fields) == cls(*fields).pack(ref), cls.name


def test_sim_state_is_forwarded_as_pymavlink_would_repack_it(vehicle):
    """SIM_STATE goes to the GCS re-addressed from the sim's frame, without a decode (unsigned MAVLink 2)."""
    from autopilot.shell.simlink import SimLink
    from autopilot.wire.simlink import SimCodec

    codec_sim = SimCodec(sysid=250)
    rx = SimLink("127.0.0.1", 9, 7)
    for alt, climb in ((10.25, -0.5), (0.0, 0.0), (1e4, 33.0)):
        data = codec_sim.sensor_frame(1234, 1012.5, 15.0, alt, climb, 0.3)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(data, rx.sock.getsockname())
            (frame,) = rx.read_frames()
        vehicle.tick.last_frame = frame
        ref = codec(vehicle.sysid)
        vehicle.mav.seq = ref.seq = 17
        buf = vehicle.services.downlink.frame("SIM_STATE", vehicle.snapshot())
        assert buf == frame.raw[0].decoded().pack(ref)
        assert ref.decode(bytearray(buf)).alt == pytest.approx(alt)
    rx.close()
