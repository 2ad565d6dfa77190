"""The hand-written sim-link framer against pymavlink, byte for byte (autopilot.wire.simlink, both ends)."""

import math
import os
import random
import socket
import struct

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from autopilot.core.records import ImuSample  # noqa: E402
from autopilot.shell.simlink import SimLink  # noqa: E402
from autopilot.wire.instance import HOME_LAT_DEG, HOME_LON_DEG  # noqa: E402
from autopilot.wire.simlink import SimCodec, battery_payload, hil_gps_payload  # noqa: E402
from sim_bridge.sim.cli import build_parser  # noqa: E402
from sim_bridge.sim.config import SimConfig  # noqa: E402
from sim_bridge.sim.process import Sim  # noqa: E402

pytestmark = pytest.mark.unit


def reference_frame(ref, seq, time_ms, press, temp, alt, climb, accel) -> bytes:
    """What the sim sent with pymavlink: sim_state_encode + scaled_pressure_encode, packed with seq, seq+1."""
    ref.seq = seq
    fields = dict.fromkeys(mavlink.MAVLink_sim_state_message.fieldnames, 0)
    fields.update(q1=1.0, zacc=-(accel + 9.81), lat=HOME_LAT_DEG, lon=HOME_LON_DEG, alt=alt, vd=-climb)
    st = ref.sim_state_encode(**fields).pack(ref)
    ref.seq = (seq + 1) % 256
    sp = ref.scaled_pressure_encode(time_ms, press, 0.0, int(round(temp * 100.0))).pack(ref)
    return st + sp


def frame_cases(n=400):
    rng = random.Random(7)
    cases = [
        (0, 1013.25, 15.0, 0.0, 0.0, -9.81),  # zacc 0, vd 0, alt 0: the payload is truncated a lot
        (0, 0.0, 0.0, 0.0, -0.0, 0.0),  # -0.0 is not a zero byte string
        (4294967295, 1e5, -40.0, 1e4, 50.0, 100.0),
        (10, float("nan"), 20.0, float("inf"), 1.0, 0.0),
    ]
    # Where the one-pack framers (vd's top byte, the temperature's high byte non-zero) give way to trimming.
    for climb in (-(2.0**-125), -(2.0**-125) * (1 - 2.0**-30), -(2.0**-126), -1e-300, 1e-300, -(2.0**-149), 2.0**-125):
        cases.append((20, 1000.0, 15.0, 5.0, climb, 0.0))
    for temp in (2.55, 2.56, 2.554, 2.555, 0.0, -0.004, -0.005, -0.01, -327.68, 327.67):
        cases.append((30, 1000.0, temp, 5.0, 1.0, 0.0))
    for k in range(n):
        cases.append(
            (
                k * 10,
                rng.uniform(800, 1100),
                rng.uniform(-20, 45),
                rng.uniform(0, 500),
                rng.choice([0.0, rng.uniform(-5, 5)]),
                rng.choice([-9.81, rng.uniform(-20, 20)]),
            )
        )
    return cases


def test_sensor_frame_matches_pymavlink_byte_for_byte():
    codec = SimCodec(sysid=250, compid=1)
    ref = mavlink.MAVLink(None, srcSystem=250, srcComponent=1)
    for case in frame_cases():
        seq = codec.seq
        mine = codec.sensor_frame(*case)
        assert mine == reference_frame(ref, seq, *case), case
    assert codec.seq == (2 * len(frame_cases())) % 256  # one sequence number per message, wrapping at 256


def test_sequence_wraps_inside_a_frame():
    codec = SimCodec()
    codec.seq = 255
    ref = mavlink.MAVLink(None, srcSystem=250, srcComponent=1)
    assert codec.sensor_frame(10, 1000.0, 15.0, 1.0, 0.5, 0.0) == reference_frame(
        ref, 255, 10, 1000.0, 15.0, 1.0, 0.5, 0.0
    )
    assert codec.seq == 1


@pytest.fixture
def link():
    sl = SimLink("127.0.0.1", 9, sysid=7, period_us=10000)
    yield sl
    sl.close()


@pytest.fixture
def tx():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield s
    s.close()


def deliver(tx, link, *datagrams):
    """Loopback UDP queues a datagram before sendto returns, so one read gets them all."""
    for d in datagrams:
        tx.sendto(d, link.sock.getsockname())
    return link.read_frames()


@pytest.mark.parametrize(
    "u",
    [
        0.0,
        0.9042,
        1.7,
        -0.0,
        1e-30,
        1e-37,
        -1e-37,
        9.9e-38,
        2.35e-38,
        1e-39,
        1e-45,
        -1e-45,
        3e38,
        math.nan,
        math.inf,
        -math.inf,
    ],
)
@pytest.mark.parametrize("lockstep", [True, False])
def test_actuator_matches_pymavlink_byte_for_byte(link, u, lockstep):
    ref = mavlink.MAVLink(None, srcSystem=7, srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1)
    for t_us in (0, 10000, 2500, 123456789012, 2**64 - 1):
        ref.seq = link.seq
        controls = [u if math.isfinite(u) else 0.0] + [0.0] * 15
        want = ref.hil_actuator_controls_encode(t_us, controls, 0, 1 if lockstep else 0).pack(ref)
        assert link.send_actuator(t_us, u, lockstep) == want
        assert link.last_reply == want


def test_heartbeat_uses_the_link_sequence(link):
    link.seq = 41
    buf = link.send_heartbeat()
    assert buf[4] == 41 and link.seq == 42
    assert mavlink.MAVLink(None).parse_buffer(buf)[0].get_type() == "HEARTBEAT"


def test_autopilot_parses_what_pymavlink_parses(link, tx):
    codec = SimCodec()
    parser = mavlink.MAVLink(None)
    for case in frame_cases(50)[:40]:
        if not all(math.isfinite(v) for v in case[1:]):
            continue
        data = codec.sensor_frame(*case)
        (f,) = deliver(tx, link, data)
        st, sp = parser.parse_buffer(data)
        assert (f.time_ms, f.press_hpa, f.temp_c) == (sp.time_boot_ms, sp.press_abs, sp.temperature / 100.0)
        assert (f.truth_alt_m, f.truth_climb_mps) == (st.alt, -st.vd)
        assert [m.get_type() for m in f.raw] == ["SIM_STATE", "SCALED_PRESSURE"]
        assert b"".join(m.get_msgbuf() for m in f.raw) == data
        # Decoded on demand, the raw messages are pymavlink's: fields, and re-packing for the GCS.
        assert f.raw[0].alt == st.alt and f.raw[0].vd == st.vd and f.raw[1].press_abs == sp.press_abs
        out = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        assert f.raw[0].pack(out) == st.pack(out)
        assert f.time_us == f.time_ms * 1000  # 100 Hz: the whole-ms grid
    assert link.slow_rx == 0


def test_fallback_to_pymavlink_for_other_datagrams(link, tx):
    ref = mavlink.MAVLink(None, srcSystem=250, srcComponent=1)
    good = reference_frame(ref, 3, 20, 1000.0, 15.0, 2.0, 0.5, 0.0)
    corrupt = bytearray(good)
    corrupt[20] ^= 0xFF
    # A corrupt SIM_STATE is dropped by pymavlink and the SCALED_PRESSURE still makes a frame (without truth);
    # a sensor frame behind another message parses as well.
    extra = ref.heartbeat_encode(6, 8, 0, 0, 0).pack(ref) + good
    first, second = deliver(tx, link, bytes(corrupt), extra)
    assert first.time_ms == 20 and math.isnan(first.truth_alt_m) and len(first.raw) == 1
    assert second.time_ms == 20 and second.truth_alt_m == pytest.approx(2.0)
    assert link.slow_rx == 2


def test_sim_parses_actuator_and_heartbeat():
    codec = SimCodec()
    ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    for u in (0.0, 0.9, 1.5):
        buf = ap.hil_actuator_controls_encode(30000, [u] + [0.0] * 15, 0, 1).pack(ap)
        assert codec.parse(buf) == [("actuator", 30000, struct.unpack("<f", struct.pack("<f", u))[0])]
    assert codec.parse(ap.heartbeat_encode(2, 8, 0, 0, 0).pack(ap)) == [("heartbeat", 0, 0.0)]
    both = ap.heartbeat_encode(2, 8, 0, 0, 0).pack(ap) + ap.hil_actuator_controls_encode(
        5, [0.5] + [0.0] * 15, 0, 1
    ).pack(ap)
    assert codec.parse(both) == [("heartbeat", 0, 0.0), ("actuator", 5, 0.5)]
    assert codec.fast_rx == 5 and codec.slow_rx == 0
    # Anything else goes to pymavlink: another message in the datagram, a corrupt frame, garbage.
    other = ap.statustext_encode(6, b"hi").pack(ap) + ap.hil_actuator_controls_encode(
        7, [0.25] + [0.0] * 15, 0, 1
    ).pack(ap)
    assert codec.parse(other) == [("actuator", 7, 0.25)]
    bad = bytearray(ap.hil_actuator_controls_encode(9, [0.25] + [0.0] * 15, 0, 1).pack(ap))
    bad[-1] ^= 0x55
    assert codec.parse(bytes(bad)) == []
    assert codec.parse(b"\xfd\x01garbage") == []
    assert codec.slow_rx == 3


def test_sim_parse_agrees_with_pymavlink_on_a_round_trip(link):
    """The autopilot's actuator frame, parsed by the sim's fast path and by pymavlink."""
    codec = SimCodec()
    parser = mavlink.MAVLink(None)
    for k in range(200):
        buf = link.send_actuator(k * 2500, 0.5 + k * 1e-3, True)
        (m,) = parser.parse_buffer(buf)
        assert codec.parse(buf) == [("actuator", m.time_usec, float(m.controls[0]))]


@pytest.mark.parametrize(
    "rate_hz,period_us", [(100.0, 10000), (400.0, 2500), (160.0, 6250), (500.0, 2000), (50.0, 20000)]
)
def test_frame_time_in_microseconds(rate_hz, period_us):
    """The sim sends floor(t / 1 ms); the autopilot recovers t exactly on its own grid."""
    sl = SimLink("127.0.0.1", 9, sysid=1, period_us=period_us)
    try:
        for k in range(2000):
            t_us = k * period_us
            assert sl.time_us(t_us // 1000) == t_us
    finally:
        sl.close()


def test_frame_time_off_grid_falls_back_to_milliseconds():
    sl = SimLink("127.0.0.1", 9, sysid=1, period_us=10000)  # the autopilot at 100 Hz, a sim at 400 Hz
    try:
        assert [sl.time_us(ms) for ms in (0, 2, 5, 7, 10)] == [0, 2000, 5000, 7000, 10000]
    finally:
        sl.close()


def test_sim_counts_microseconds_and_answers_both_reply_forms():
    s = Sim(SimConfig.from_args(build_parser().parse_args(["--rate-hz", "400", "--port", "0", "--duration", "1"])))
    try:
        s.k = 3
        assert (s.time_us, s.time_ms) == (7500, 7)
        assert s._answers(7500) and s._answers(7000) and not s._answers(5000) and not s._answers(10000)
        s.k = 400
        assert s.done()
    finally:
        s.close()


# -- the GPS and battery reports (HIL_GPS, BATTERY_STATUS) in the sensor frame --------------------------------
def reference_with_reports(ref, seq, time_ms, press, temp, alt, climb, accel, gps=None, battery=None) -> bytes:
    """What pymavlink packs: SIM_STATE, [HIL_GPS], [BATTERY_STATUS], SCALED_PRESSURE with seq, seq+1, ..."""
    out = b""
    fields = dict.fromkeys(mavlink.MAVLink_sim_state_message.fieldnames, 0)
    fields.update(q1=1.0, zacc=-(accel + 9.81), lat=HOME_LAT_DEG, lon=HOME_LON_DEG, alt=alt, vd=-climb)
    msgs = [ref.sim_state_encode(**fields)]
    if gps is not None:
        t_us, fix, lat, lon, alt_mm, eph, epv, sats = gps
        msgs.append(ref.hil_gps_encode(t_us, fix, lat, lon, alt_mm, eph, epv, 65535, 0, 0, 0, 65535, sats))
    if battery is not None:
        volts, amps, mah, pct, cells = battery
        cell_mv = min(int(round(volts * 1000.0 / cells)), 65534)
        msgs.append(
            ref.battery_status_encode(
                0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767,
                [cell_mv] * cells + [65535] * (10 - cells), min(max(int(round(amps * 100.0)), -1), 32767),
                int(round(mah)), -1, pct, 0, 0, [0, 0, 0, 0], 0, 0,
            )
        )  # fmt: skip
    msgs.append(ref.scaled_pressure_encode(time_ms, press, 0.0, int(round(temp * 100.0))))
    for k, m in enumerate(msgs):
        ref.seq = (seq + k) % 256
        out += m.pack(ref)
    return out


def report_cases(n=300):
    rng = random.Random(11)
    out = [
        ((0, 1, 0, 0, 0, 65535, 65535, 0), (16.8, 0.0, 0.0, 100, 4)),  # NO_FIX; motors off, nothing used yet
        ((2**63, 3, -900_000_000, 1_800_000_000, -(2**31), 1, 1, 255), (0.0, 400.0, 2**31 - 1, 0, 1)),  # extremes
        ((20_000, 3, 473977420, 85455940, 488_000, 72, 120, 10), (14.8, 17.9, 4500.4, 10, 10)),
    ]
    for k in range(n):
        lat, lon = rng.randint(-900_000_000, 900_000_000), rng.randint(-1_800_000_000, 1_800_000_000)
        alt_mm, eph, epv = rng.randint(-1_000_000, 9_000_000), rng.randint(1, 65535), rng.randint(1, 65535)
        gps = (k * 200_000, rng.choice([1, 3]), lat, lon, alt_mm, eph, epv, rng.randint(0, 30))
        bat = (rng.uniform(3, 60), rng.uniform(0, 100), rng.uniform(0, 20000), rng.randint(0, 100), rng.randint(1, 10))
        out.append((gps if rng.random() < 0.7 else None, bat if rng.random() < 0.7 else None))
    return out


def test_reports_in_the_sensor_frame_match_pymavlink_byte_for_byte():
    codec = SimCodec(sysid=250, compid=1)
    ref = mavlink.MAVLink(None, srcSystem=250, srcComponent=1)
    for gps, bat in report_cases():
        seq = codec.seq
        base = (k := seq * 10, 1000.0 + seq * 0.01, 15.0, 488.0 + seq, 0.5, 0.0)
        mine = codec.sensor_frame(
            *base,
            hil_gps_payload(*gps) if gps else None,
            battery_payload(*bat) if bat else None,
        )
        assert mine == reference_with_reports(ref, seq, *base, gps=gps, battery=bat), (k, gps, bat)
        assert codec.seq == (seq + 2 + (gps is not None) + (bat is not None)) % 256


def test_autopilot_reads_the_reports_on_the_fast_path(link, tx):
    codec = SimCodec()
    parser = mavlink.MAVLink(None)
    for gps, bat in report_cases(60):
        data = codec.sensor_frame(
            100,
            1000.0,
            15.0,
            10.0,
            0.0,
            0.0,
            hil_gps_payload(*gps) if gps else None,
            battery_payload(*bat) if bat else None,
        )
        tx.sendto(data, link.sock.getsockname())
        (f,) = link.read_frames()
        msgs = {m.get_type(): m for m in parser.parse_buffer(data)}
        assert b"".join(m.get_msgbuf() for m in f.raw) == data  # the tlog keeps every message received
        assert f.raw[0].get_type() == "SIM_STATE" and f.raw[-1].get_type() == "SCALED_PRESSURE"
        if gps is None:
            assert f.gps is None
        else:
            g = msgs["HIL_GPS"]
            assert f.gps == (g.time_usec / 1e6, g.fix_type, g.lat, g.lon, g.alt / 1000.0, g.eph, g.epv,
                             g.satellites_visible)  # fmt: skip
        if bat is None:
            assert f.battery is None
        else:
            b = msgs["BATTERY_STATUS"]
            cells = [v for v in b.voltages if v != 65535]
            assert f.battery.cells == len(cells) == bat[4]
            assert f.battery.voltage_v == pytest.approx(sum(cells) / 1000.0)
            assert f.battery.current_a == pytest.approx(b.current_battery / 100.0)
            assert f.battery.consumed_mah == b.current_consumed
            assert abs(f.battery.voltage_v - bat[0]) <= 0.0005 * bat[4] + 1e-9
    assert link.slow_rx == 0


def test_reports_read_by_pymavlink_when_the_datagram_is_not_the_fast_kind(link, tx):
    ref = mavlink.MAVLink(None, srcSystem=250, srcComponent=1)
    gps = (5_000_000, 3, 473977420, 85455940, 488_123, 72, 120, 10)
    bat = (15.2, 18.25, 1234.0, 75, 4)
    data = ref.heartbeat_encode(6, 8, 0, 0, 0).pack(ref) + reference_with_reports(
        ref, 1, 5000, 1000.0, 15.0, 1.0, 0.0, 0.0, gps, bat
    )
    tx.sendto(data, link.sock.getsockname())
    (f,) = link.read_frames()
    assert link.slow_rx == 1
    assert f.gps == (5.0, 3, 473977420, 85455940, 488.123, 72, 120, 10)
    assert f.battery.cells == 4 and f.battery.voltage_v == pytest.approx(15.2) and f.battery.consumed_mah == 1234
    assert f.battery.current_a == pytest.approx(18.25)
    assert [m.get_type() for m in f.raw] == ["SIM_STATE", "HIL_GPS", "BATTERY_STATUS", "SCALED_PRESSURE"]


def test_unknown_current_reads_as_nan(link, tx):
    codec = SimCodec()
    tx.sendto(codec.sensor_frame(0, 1000.0, 15.0, 0.0, 0.0, 0.0, None, battery_payload(16.0, -5.0, 0.0, 100, 4)),
              link.sock.getsockname())  # fmt: skip
    (f,) = link.read_frames()
    assert math.isnan(f.battery.current_a)


def test_rangefinder_report_rides_the_frame_and_a_failure_goes_back(link, tx):
    """DISTANCE_SENSOR in the sensor frame reaches the core's record (fast path, in range and out of it); an
    injected failure goes to the sim as COMMAND_LONG(MAV_CMD_INJECT_FAILURE) and the sim's codec reads it."""
    from autopilot.wire.simlink import distance_payload

    codec = SimCodec()
    for d, expect in ((5.12, 5.12), (math.nan, math.nan)):
        frame = codec.sensor_frame(0, 1000.0, 15.0, 0.0, 0.0, 0.0, rng=distance_payload(0, d, 0.05, 8.0, 0.02))
        tx.sendto(frame, link.sock.getsockname())
        (f,) = link.read_frames()
        assert f.rng.min_m == 0.05 and f.rng.max_m == 8.0
        assert (math.isnan(f.rng.distance_m) and math.isnan(expect)) or f.rng.distance_m == pytest.approx(expect)
        assert [m.get_type() for m in f.raw] == ["SIM_STATE", "DISTANCE_SENSOR", "SCALED_PRESSURE"]
    assert link.slow_rx == 0
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sim.bind(("127.0.0.1", 0))
    sim.settimeout(2.0)
    link.addr = sim.getsockname()
    link.send_failure(mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_TYPE_WRONG)
    got = [codec.parse(sim.recvfrom(65535)[0]) for _ in range(2)]  # sent twice: a lost datagram must not lose it
    sim.close()
    assert got == [[("failure", mavlink.FAILURE_UNIT_SENSOR_GPS, float(mavlink.FAILURE_TYPE_WRONG))]] * 2


# -- the IMU (HIL_SENSOR) in the sensor frame ------------------------------------------------------------------
def imu_cases(n=300):
    rng = random.Random(13)
    nan = math.nan
    out = [
        (0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0.2128, 0.0119, 0.4313, 0b111111111),
        (nan, nan, nan, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 0b111111000),  # accelerometer OFF
        (nan,) * 9 + (0,),  # everything OFF: the zero fields and id are trimmed away
        (0.0,) * 9 + (0,),
        (-0.0, 1e-30, -156.9, 35.0, -35.0, 1e9, -4.0, 4.0, math.inf, 0b111),
    ]
    for _ in range(n):
        vals = [rng.gauss(0, 1) for _ in range(6)] + [rng.uniform(-1, 1) for _ in range(3)]
        vals[2] -= 9.81
        out.append((*vals, rng.choice([0b111111111, 0b111111000, 0b000111111, 0])))
    return out


def test_hil_sensor_matches_pymavlink_byte_for_byte():
    codec = SimCodec(sysid=250, compid=1)
    ref = mavlink.MAVLink(None, srcSystem=250, srcComponent=1)
    for k, imu in enumerate(imu_cases()):
        seq = codec.seq
        t_us = k * 10_000 + (2**40 if k % 7 == 0 else 0)
        base = (t_us // 1000, 1000.0, 15.0, 488.0, 0.5, 0.0)
        mine = codec.sensor_frame(*base, imu=(t_us, imu))
        ref.seq = (seq + 2) % 256
        sp = ref.scaled_pressure_encode(base[0], 1000.0, 0.0, 1500).pack(ref)
        st = reference_frame(ref, seq, *base)[: -len(sp)]  # SIM_STATE as before
        ref.seq = (seq + 1) % 256
        hs = ref.hil_sensor_encode(t_us, *imu[:9], 0.0, 0.0, 0.0, 0.0, imu[9], 0).pack(ref)
        assert mine == st + hs + sp, (k, imu)  # HIL_SENSOR just before SCALED_PRESSURE, which stays last
        assert codec.seq == (seq + 3) % 256


def test_autopilot_reads_the_imu_on_the_fast_path_and_the_slow_one(link, tx):
    codec = SimCodec()
    parser = mavlink.MAVLink(None)
    for k, imu in enumerate(imu_cases(60)):
        gps = hil_gps_payload(k * 10_000, 3, 1, 2, 488_000, 72, 120, 10) if k % 3 == 0 else None
        data = codec.sensor_frame(k * 10, 1000.0, 15.0, 10.0, 0.0, 0.0, gps, imu=(k * 10_000, imu))
        tx.sendto(data, link.sock.getsockname())
        (f,) = link.read_frames()
        m = {x.get_type(): x for x in parser.parse_buffer(data)}["HIL_SENSOR"]
        want = (m.time_usec / 1e6, m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro, m.xmag, m.ymag, m.zmag,
                m.fields_updated)  # fmt: skip
        assert type(f.imu) is ImuSample and len(f.imu) == len(ImuSample._fields) and f == type(f)(*f)
        assert all((a == b) or (math.isnan(a) and math.isnan(b)) for a, b in zip(f.imu, want, strict=True))
        assert f.imu.fields == imu[9]
        types = ["SIM_STATE"] + (["HIL_GPS"] if gps else []) + ["HIL_SENSOR", "SCALED_PRESSURE"]
        assert [x.get_type() for x in f.raw] == types
        assert b"".join(x.get_msgbuf() for x in f.raw) == data  # the tlog keeps HIL_SENSOR as received
        assert (f.gps is not None) == (gps is not None)
    assert link.slow_rx == 0
    ref = mavlink.MAVLink(None, srcSystem=250, srcComponent=1)
    imu = imu_cases()[0]
    slow = (ref.heartbeat_encode(6, 8, 0, 0, 0).pack(ref)
            + ref.hil_sensor_encode(20_000, *imu[:9], 0, 0, 0, 0, imu[9], 0).pack(ref)
            + ref.scaled_pressure_encode(20, 1000.0, 0.0, 1500).pack(ref))  # fmt: skip
    (f,) = deliver(tx, link, slow)
    assert link.slow_rx == 1
    assert f.imu == pytest.approx((0.02, *[struct.unpack("<f", struct.pack("<f", v))[0] for v in imu[:9]], imu[9]))
    assert [x.get_type() for x in f.raw] == ["HIL_SENSOR", "SCALED_PRESSURE"]
    (f,) = deliver(tx, link, codec.sensor_frame(30, 1000.0, 15.0, 10.0, 0.0, 0.0))
    assert f.imu is None  # a frame without HIL_SENSOR (vtol-sim --no-imu)


def test_the_sim_sends_hil_sensor_every_tick_unless_no_imu():
    parser = mavlink.MAVLink(None)
    for argv, want in (([], True), (["--no-imu"], False)):
        s = Sim(SimConfig.from_args(build_parser().parse_args(["--port", "0", *argv])))
        try:
            for _ in range(25):
                msgs = parser.parse_buffer(s.frame())
                types = [m.get_type() for m in msgs]
                assert types[-1] == "SCALED_PRESSURE"
                assert ("HIL_SENSOR" in types) == want
                if want:
                    hs = msgs[-2]
                    assert hs.get_type() == "HIL_SENSOR" and hs.time_usec == s.time_us and hs.fields_updated == 511
                    assert hs.zacc == pytest.approx(-9.81, abs=0.2) and hs.id == 0
                s._advance(0.0)
        finally:
            s.close()
