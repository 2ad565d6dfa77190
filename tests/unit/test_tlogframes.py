"""The tlog read as columns (``gcs_scripts.tlogframes``) against pymavlink reading it message by message.

The tlog is written here as a vehicle and a ground station write one: MAVLink 2 frames with trailing zeros trimmed,
MAVLink 1 frames, signed frames, the simulator's SIM_STATE and the vehicle's forwarded copy, every series the
reader keeps, commands and their ACKs, mission events, and one frame whose CRC is broken (pymavlink's BAD_DATA).
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_scripts import logread, tlogframes

pytestmark = pytest.mark.unit

EPOCH_S = 1_700_000_000.0


def _vehicle_tick(veh, k: int) -> list:
    t_ms = 10 * k
    alt = min(0.01 * k, 5.0)
    return [
        veh.heartbeat_encode(2, 3, 129 if k > 50 else 1, 5 if k < 300 else 9, 4),
        veh.altitude_encode(t_ms * 1000, alt + 0.03 * math.sin(k), 0, 0, 0, 0, 0),
        veh.local_position_ned_encode(t_ms, 0, 0, -alt, 0, 0, -1.0 if k < 500 else 0.0),
        veh.position_target_local_ned_encode(t_ms, 1, 0, 0, 0, -alt - 0.1, 0, 0, -1.0, 0, 0, 0.2, 0, 0),
        veh.hil_actuator_controls_encode(t_ms * 1000, [0.5 + 1e-4 * k, *[0.0] * 15], 0, 0),
        veh.pid_tuning_encode(8, 0.1 * k, 0.01, 0.0, 0.2, 0.3, 0.4),  # 0.0: a field MAVLink 2 may trim
        veh.estimator_status_encode(t_ms * 1000, 2 if k % 7 else 0, 0.1, 0.2, 0.0, 0.5, 0, 0, 0.3, 0),
        veh.extended_sys_state_encode(0, mavlink.MAV_LANDED_STATE_IN_AIR if k > 60 else 1),
        veh.sim_state_encode(1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 100 + alt, 0, 0, 0, 0, -0.5),
    ]


def write_tlog(path: Path, garbage_at: int | None = None) -> None:
    veh = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    sim = mavlink.MAVLink(None, srcSystem=logread.SIM_SYSID, srcComponent=1)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    signed = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
    signed.signing.secret_key = bytes(range(32))
    signed.signing.sign_outgoing = True
    out = bytearray()

    def put(frame: bytes, t_s: float) -> None:
        out.extend(struct.pack(">Q", int((EPOCH_S + t_s) * 1e6)) + frame)

    put(veh.altitude_encode(0, 1.0, 0, 0, 0, 0, 0).pack(veh), 0.0)  # before the vehicle's first heartbeat: dropped
    for k in range(700):
        t = 0.01 * k
        put(
            sim.sim_state_encode(1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 100 + 0.01 * k, 0, 0, 0, 0, -1).pack(sim),
            t,
        )
        for msg in _vehicle_tick(veh, k):
            put(msg.pack(veh), t + 0.001)
        if k == 100:
            put(gcs.command_long_encode(1, 1, 22, 0, 0, 0, 0, math.nan, 0, 0, 5.0).pack(gcs, force_mavlink1=True), t)
            put(veh.command_ack_encode(22, 0).pack(veh), t + 0.002)
            put(signed.command_long_encode(1, 1, 21, 0, 0, 0, 0, 0, 0, 0, 0).pack(signed), t + 0.003)
            put(veh.statustext_encode(6, b"Takeoff to 5.0 m").pack(veh), t + 0.004)
            put(veh.param_value_encode(b"WP_ALT_ACC", 0.2, 9, 300, 12).pack(veh), t + 0.004)
        if k == 200:
            broken = bytearray(veh.local_position_ned_encode(2000, 0, 0, -99, 0, 0, 0).pack(veh))
            broken[-1] ^= 0xFF  # its CRC: pymavlink's BAD_DATA, not a row
            put(bytes(broken), t + 0.005)
            put(gcs.mission_count_encode(1, 1, 1, 0).pack(gcs), t)
            put(veh.mission_item_reached_encode(1).pack(veh), t + 0.006)
            put(veh.mission_current_encode(1, 2, 2).pack(veh), t + 0.006)
        if garbage_at == k:
            out.extend(b"\x00\x17not a record")
    path.write_bytes(bytes(out))


def by_pymavlink(path: Path) -> logread.FlightLog:
    reader = logread._TlogReader()
    logread.read_messages(path, reader.feed)
    return reader.flight_log(path)


def assert_same(a: logread.FlightLog, b: logread.FlightLog) -> None:
    assert a.sysid == b.sysid
    assert set(a.series) == set(b.series)
    for name, series in b.series.items():
        assert set(a.series[name]) == set(series), name
        for key, want in series.items():
            got = a.series[name][key]
            assert got.dtype == want.dtype and np.array_equal(got, want, equal_nan=True), (name, key)
    assert a.texts == b.texts and a.params == b.params
    assert repr([vars(c) for c in a.commands]) == repr([vars(c) for c in b.commands])
    assert a.mission.reached == b.mission.reached and a.mission.current == b.mission.current
    assert a.mission.replaced_t == b.mission.replaced_t
    assert [(t, sorted(items)) for t, items in a.mission.transfers] == [
        (t, sorted(items)) for t, items in b.mission.transfers
    ]


def test_columns_give_what_pymavlink_gives_for_every_series_and_event(tmp_path):
    path = tmp_path / "flight.tlog"
    write_tlog(path)
    frames = tlogframes.index(path.read_bytes())
    log, ref = logread.read_tlog(path), by_pymavlink(path)
    assert_same(log, ref)
    assert len(log["est"]["t"]) == 700 and -99 not in log["est"]["alt"]  # the broken frame is not a row
    assert len(log["truth"]["t"]) == 700 and log.commands[0].result == 0 and len(log.commands) == 2
    assert len(frames) == 1 + 700 * 10 + 5 + 4 and (~frames.v2).sum() == 1


def test_columns_match_pymavlink_field_by_field(tmp_path):
    path = tmp_path / "flight.tlog"
    write_tlog(path)
    frames = tlogframes.index(path.read_bytes())
    mav = mavlink.MAVLink(None)
    for name, field in (("HIL_ACTUATOR_CONTROLS", "controls"), ("PID_TUNING", "FF"), ("SIM_STATE", "alt")):
        rows, cols = tlogframes.columns(frames, name, frames.where(name))
        want = [getattr(mav.decode(frames.frame(k)), field) for k in rows.tolist()]
        assert np.array_equal(cols[field], np.asarray(want, dtype=cols[field].dtype)), name


def test_a_file_that_is_not_a_clean_run_of_records_is_read_by_pymavlink(tmp_path):
    path = tmp_path / "garbled.tlog"
    write_tlog(path, garbage_at=300)
    with pytest.raises(tlogframes.Irregular):
        tlogframes.index(path.read_bytes())
    log = logread.read_tlog(path)
    assert_same(log, by_pymavlink(path))
    assert len(log["est"]["t"]) >= 690  # pymavlink resynchronises after the garbage


def test_a_last_record_cut_short_ends_the_index_as_it_ends_pymavlinks_reading(tmp_path):
    """A tlog the vehicle is still writing: its last record only partly on disk."""
    path = tmp_path / "growing.tlog"
    write_tlog(path)
    whole = len(tlogframes.index(path.read_bytes()))
    path.write_bytes(path.read_bytes()[:-7])
    assert len(tlogframes.index(path.read_bytes())) == whole - 1
    assert_same(logread.read_tlog(path), by_pymavlink(path))


def test_messages_gives_the_types_named_in_file_order_as_pymavlink_does(tmp_path):
    path = tmp_path / "flight.tlog"
    write_tlog(path)
    names = ("COMMAND_LONG", "MISSION_CURRENT", "HEARTBEAT")
    got = [(m.get_type(), m._timestamp, m.get_msgbuf()) for m in tlogframes.messages(path, names)]
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    want = []
    while (m := conn.recv_match(type=list(names))) is not None:
        want.append((m.get_type(), m._timestamp, m.get_msgbuf()))
    assert got == want and len(got) == 2 + 1 + 700


def test_bytes_that_are_not_a_tlog_are_a_log_error_not_a_crash(tmp_path):
    path = tmp_path / "noise.tlog"
    path.write_bytes(np.random.default_rng(7).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(logread.LogError, match="noise.tlog: "):
        logread.read_tlog(path)
    (tmp_path / "empty.tlog").write_bytes(b"")
    with pytest.raises(logread.LogError, match="no vehicle messages"):
        logread.read_tlog(tmp_path / "empty.tlog")
