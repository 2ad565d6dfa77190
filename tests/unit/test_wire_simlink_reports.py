"""The sim link's GPS and battery reports (HIL_GPS, BATTERY_STATUS) against pymavlink, byte for byte, and the
autopilot's parse of them (fast path and pymavlink's)."""

import math
import os
import random
import socket

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from autopilot.shell.simlink import SimLink  # noqa: E402
from autopilot.wire.instance import HOME_LAT_DEG, HOME_LON_DEG  # noqa: E402
from autopilot.wire.simlink import SimCodec, battery_payload, hil_gps_payload  # noqa: E402

pytestmark = pytest.mark.unit


def reference(ref, seq, time_ms, press, temp, alt, climb, accel, gps=None, battery=None) -> bytes:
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


def cases(n=300):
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
    for gps, bat in cases():
        seq = codec.seq
        base = (k := seq * 10, 1000.0 + seq * 0.01, 15.0, 488.0 + seq, 0.5, 0.0)
        mine = codec.sensor_frame(
            *base,
            hil_gps_payload(*gps) if gps else None,
            battery_payload(*bat) if bat else None,
        )
        assert mine == reference(ref, seq, *base, gps=gps, battery=bat), (k, gps, bat)
        assert codec.seq == (seq + 2 + (gps is not None) + (bat is not None)) % 256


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


def test_autopilot_reads_the_reports_on_the_fast_path(link, tx):
    codec = SimCodec()
    parser = mavlink.MAVLink(None)
    for gps, bat in cases(60):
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
    data = ref.heartbeat_encode(6, 8, 0, 0, 0).pack(ref) + reference(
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
