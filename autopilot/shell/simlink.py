"""The autopilot's end of the sim link (DESIGN.md section 3).

The autopilot sends to the sim's fixed port (HEARTBEAT first, repeated until sensor frames arrive); the
sim answers the latest sender. A sensor frame is SIM_STATE (truth, for logs only), HIL_GPS, BATTERY_STATUS and
DISTANCE_SENSOR on the ticks they are due, HIL_SENSOR (the IMU) on every tick the sim has one, then
SCALED_PRESSURE, whose ``time_boot_ms`` is the sim time the frame belongs to. Our answer is HIL_ACTUATOR_CONTROLS
with ``time_usec`` = that time, ``controls[0]`` = u and ``flags`` bit 0 = lockstep.

Sim time is kept in microseconds. The sim runs on the grid k·period (a whole number of µs, e.g. 2500 µs at
400 Hz) and sends ``time_boot_ms`` = floor(t / 1 ms); since every period is at least 2 ms, the grid point in
[time_boot_ms, time_boot_ms + 1 ms) is unique and is the frame's exact time (``SensorFrame.time_us``). A sim on
another grid gets time_boot_ms · 1000, as before.

The frame format (both ends) is :mod:`autopilot.wire.simlink`; this module holds the socket. A datagram the
fast parser does not recognise goes to pymavlink's parser.
"""

from __future__ import annotations

import math
import socket
from typing import NamedTuple

from autopilot.core.hotpath import new_record
from autopilot.core.records import BatteryReading, GpsFix, ImuSample, RangeReading
from autopilot.wire.dialect import MAV, codec, parse_all
from autopilot.wire.framing import split_v2
from autopilot.wire.shm import DOORBELL, Mailboxes
from autopilot.wire.shm import enabled as shm_enabled
from autopilot.wire.simlink import (
    BAT_CELLS,
    BAT_CONSUMED,
    BAT_CURRENT,
    BATTERY_STATUS,
    GPS_ALT,
    GPS_EPH,
    GPS_EPV,
    GPS_FIX,
    GPS_LAT,
    GPS_LON,
    GPS_SATS,
    GPS_T,
    HIL_GPS,
    HIL_SENSOR,
    IMU_FIELDS,
    IMU_T,
    MAX_CELLS,
    SCALED_PRESSURE,
    SENSOR_MSGS,
    SIM_STATE,
    SS_ALT,
    SS_VD,
    UINT16_MAX,
    actuator_frame,
    distance_m,
    failure_frame,
)

from .raw_message import RawMessage, raw_message


class SensorFrame(NamedTuple):
    """One sensor frame (immutable; a NamedTuple: built every tick, cheaper than a frozen dataclass)."""

    time_ms: int  # SCALED_PRESSURE.time_boot_ms as received
    press_hpa: float
    temp_c: float
    truth_alt_m: float
    truth_climb_mps: float
    raw: tuple  # the frame's messages as received, for the tlog
    time_us: int  # the frame's exact sim time, µs (see the module docstring)
    gps: GpsFix | None = None  # a GPS report in this frame
    battery: BatteryReading | None = None  # a battery report in this frame
    rng: RangeReading | None = None  # a rangefinder report in this frame
    imu: ImuSample | None = None  # an IMU report (HIL_SENSOR) in this frame


def gps_fix(v: tuple) -> GpsFix:
    """HIL_GPS's fields (wire order) as the core's record."""
    return GpsFix(
        v[GPS_T] / 1e6, v[GPS_FIX], v[GPS_LAT], v[GPS_LON], v[GPS_ALT] / 1000.0, v[GPS_EPH], v[GPS_EPV], v[GPS_SATS]
    )


def imu_sample(v: tuple) -> ImuSample:
    """HIL_SENSOR's fields in wire order (pymavlink's) as the core's record: time, the nine body-FRD values,
    fields_updated's low 16 bits, as the fast path's HIL_SENSOR_IN reads them (only the time is converted)."""
    return new_record(ImuSample, (v[IMU_T] / 1e6, *v[1:IMU_FIELDS], v[IMU_FIELDS] & 0xFFFF))


def battery_reading(v: tuple) -> BatteryReading:
    """BATTERY_STATUS's fields (wire order) as the core's record: the cells up to the first UINT16_MAX summed
    (MAVLink common.xml: the pack voltage alone sits in cell 0 when cells are not measured)."""
    volts, cells = 0.0, 0
    for mv in v[BAT_CELLS : BAT_CELLS + MAX_CELLS]:
        if mv == UINT16_MAX:
            break
        volts += mv
        cells += 1
    current = v[BAT_CURRENT]
    return BatteryReading(volts / 1000.0, current / 100.0 if current >= 0 else float("nan"), v[BAT_CONSUMED], cells)


def _wire_fields(msg) -> tuple:
    """A pymavlink message's fields in wire order (arrays flattened), as the fast parser gives them: its payload
    as received (MAVLink 1 or 2), zero-filled to the full length."""
    buf = bytes(msg.get_msgbuf())
    head = 10 if buf[0] == 0xFD else 6
    unpacker = SENSOR_MSGS[msg.get_msgId()][2]
    return unpacker.unpack(buf[head : head + buf[1]].ljust(unpacker.size, b"\0")[: unpacker.size])


class SimLink:
    def __init__(self, host: str, port: int, sysid: int, period_us: int | None = None, mailboxes: bool = False) -> None:
        """``mailboxes``: meet a sim on this machine in shared memory (a spinning lockstep autopilot)."""
        self.addr = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if host.startswith("127.") else "0.0.0.0", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.setblocking(False)
        self.period_us = period_us
        self.parser = codec(0)
        self.decoder = codec(0)  # decodes RawMessage on demand; separate from the stream parser's state
        self.mav = codec(sysid)
        self.sysid, self.compid = sysid, self.mav.srcComponent
        self.seq = 0  # MAVLink sequence number of our messages on this link
        self._truth: tuple[float, float, object] | None = None
        self._extra: list | None = None  # this frame's reports so far: [gps, battery, rng, *raw]
        self._imu: tuple[ImuSample, object] | None = None  # this frame's IMU report and its message
        self.frames_rx = 0
        self.slow_rx = 0  # datagrams that needed pymavlink's parser
        self.last_reply: bytes | None = None
        # A spinning lockstep autopilot and its sim on one machine meet in shared memory (autopilot.wire.shm); the
        # frames that come through the mailboxes are answered there.
        self.wants_box = mailboxes and host.startswith("127.") and shm_enabled()
        self.box: Mailboxes | None = None
        self.via_box = False  # the last frame came through the mailboxes
        self._ahead = b""  # messages for the sim (injected failures) that go ahead of the next reply in the mailbox

    def fileno(self) -> int:
        return self.sock.fileno()

    def time_us(self, time_ms: int) -> int:
        """The sim-grid time in [time_ms, time_ms + 1 ms), or time_ms · 1000 when there is none."""
        base = time_ms * 1000
        p = self.period_us
        if p:
            t = -(-base // p) * p
            if t - base < 1000:
                return t
        return base

    def read_frames(self, max_frames: int | None = None) -> list[SensorFrame]:
        """The sensor frames waiting, all of them or the first ``max_frames`` (the loops read one at a time and
        so save the failing recv() that ends a drain). Datagrams that hold no frame are consumed on the way."""
        frames: list[SensorFrame] = []
        box = self.box
        if box is not None:
            data = box.take_frame()
            if data is not None:
                if box.owned():
                    self.via_box = True
                    self._parse(data, frames, False)
                    if max_frames is not None and len(frames) >= max_frames:
                        return frames
                else:  # a newer autopilot took the mailboxes over
                    self.detach()
        while max_frames is None or len(frames) < max_frames:
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return frames
            except OSError:
                return frames
            if len(data) == 1:  # DOORBELL: a frame waits in the mailbox
                continue
            self.via_box = False
            self._parse(data, frames)
        return frames

    def _parse(self, data: bytes, frames: list[SensorFrame], checked: bool = True) -> None:
        """One datagram's messages; a frame's last one (SCALED_PRESSURE) adds the frame to ``frames``. From the
        mailboxes, the CRCs are not checked (``checked=False``): those bytes never crossed a wire."""
        parts = split_v2(data, SENSOR_MSGS, checked)
        if parts is None:
            self._read_slow(data, frames)
        else:
            decoder = self.decoder
            for msgid, v, start, end in parts:  # the messages of every tick first, then the sensors' at their rates
                if msgid == SIM_STATE:
                    self._truth = (
                        v[SS_ALT],
                        -v[SS_VD],
                        new_record(RawMessage, (data[start:end], "SIM_STATE", decoder)),
                    )
                elif msgid == SCALED_PRESSURE:
                    t_ms, press, _diff, temp, _tdiff = v
                    msg = new_record(RawMessage, (data[start:end], "SCALED_PRESSURE", decoder))
                    self._add_frame(frames, t_ms, press, temp, msg)
                elif msgid == HIL_SENSOR:  # imu_sample(v), written out: every tick with an IMU has one
                    sample = new_record(ImuSample, (v[IMU_T] / 1e6, *v[1 : IMU_FIELDS + 1]))
                    self._imu = (sample, new_record(RawMessage, (data[start:end], "HIL_SENSOR", decoder)))
                elif msgid == HIL_GPS:
                    self._add_extra(0, gps_fix(v), raw_message(data[start:end], "HIL_GPS", decoder))
                elif msgid == BATTERY_STATUS:
                    self._add_extra(1, battery_reading(v), raw_message(data[start:end], "BATTERY_STATUS", decoder))
                else:
                    self._add_extra(
                        2, RangeReading(*distance_m(v)), raw_message(data[start:end], "DISTANCE_SENSOR", decoder)
                    )

    def _add_extra(self, slot: int, record: object, msg: object) -> None:
        extra = self._extra
        if extra is None:
            extra = self._extra = [None, None, None]
        extra[slot] = record
        extra.append(msg)

    def _read_slow(self, data: bytes, frames: list) -> None:
        self.slow_rx += 1
        for msg in parse_all(self.parser, data):
            t = msg.get_type()
            if t == "SIM_STATE":
                self._truth = (msg.alt, -msg.vd, msg)
            elif t == "HIL_SENSOR":
                self._imu = (imu_sample(_wire_fields(msg)), msg)
            elif t in ("HIL_GPS", "BATTERY_STATUS", "DISTANCE_SENSOR"):
                fields = _wire_fields(msg)
                if t == "HIL_GPS":
                    self._add_extra(0, gps_fix(fields), msg)
                elif t == "BATTERY_STATUS":
                    self._add_extra(1, battery_reading(fields), msg)
                else:
                    self._add_extra(2, RangeReading(*distance_m(fields)), msg)
            elif t == "SCALED_PRESSURE":
                self._add_frame(frames, msg.time_boot_ms, msg.press_abs, msg.temperature, msg)

    def _add_frame(self, frames: list, t_ms: int, press: float, temp_cdeg: int, msg) -> None:
        truth, extra, imu = self._truth, self._extra, self._imu
        alt, climb, truth_msg = truth if truth else (math.nan, math.nan, None)
        raw: tuple[object, ...]
        sample: ImuSample | None = None
        if extra is None:  # a frame of the barometer alone, or with the IMU's report (most ticks)
            if imu is None:
                raw = (truth_msg, msg) if truth_msg is not None else (msg,)
            else:  # SIM_STATE, HIL_SENSOR, SCALED_PRESSURE
                sample, imu_msg = imu
                raw = (truth_msg, imu_msg, msg) if truth_msg is not None else (imu_msg, msg)
                self._imu = None
            frames.append(new_record(SensorFrame, (t_ms, press, temp_cdeg / 100.0, alt, climb, raw,
                                                   self.time_us(t_ms), None, None, None, sample)))  # fmt: skip
        else:
            # SIM_STATE first (the downlink forwards raw[0] as the truth), the reports, HIL_SENSOR, SCALED_PRESSURE.
            raw = (truth_msg, msg) if truth_msg is not None else (msg,)
            reports = (extra[0], extra[1], extra[2])
            middle = tuple(extra[3:])
            if imu is not None:
                middle += (imu[1],)
                sample = imu[0]
            raw = raw[:-1] + middle + (msg,)
            frame = new_record(SensorFrame, (t_ms, press, temp_cdeg / 100.0, alt, climb, raw, self.time_us(t_ms),
                                             *reports, sample))  # fmt: skip
            frames.append(frame)
            self._extra = self._imu = None
        self._truth = None
        self.frames_rx += 1

    def send_actuator(self, time_usec: int, u: float, lockstep: bool) -> bytes:
        """HIL_ACTUATOR_CONTROLS(time_usec, controls = [u, 0 × 15], mode 0, flags), as pymavlink would pack it."""
        seq = self.seq
        self.seq = (seq + 1) & 0xFF
        buf = actuator_frame(seq, self.sysid, self.compid, time_usec, u, lockstep)
        self.last_reply = buf
        self._reply(buf)
        return buf

    def _reply(self, buf: bytes) -> None:
        """A reply goes back the way its frame came: through the mailboxes (with what waits to go ahead of it) or
        by UDP."""
        box = self.box
        if self.via_box and box is not None and box.post_reply(self._ahead + buf):
            self._ahead = b""
            if box.sim_sleeps():
                self._send(DOORBELL)
        else:
            self._send(buf)

    def attach(self) -> None:
        """(Again) to the sim's mailboxes, when the vehicle wants them: at each knock, so a restarted sim's new file
        is found."""
        if not self.wants_box:
            return
        if self.box is not None:
            if self.box.current() and self.box.owned():
                return
            self.detach()
        self.box = Mailboxes.attach(self.addr[1], self.sock.getsockname()[1])

    def detach(self) -> None:
        if self.box is not None:
            self.box.close()
            self.box = None
        self.via_box = False
        if self._ahead:
            self._send(self._ahead)
            self._ahead = b""

    def frame_waiting(self) -> bool:
        """A frame waits in the mailboxes (the lockstep loop's spin reads this before the sockets)."""
        box = self.box
        return box is not None and box.frame_waiting()

    def send_failure(self, unit: int, failure_type: int) -> None:
        """Forward an injected failure (MAV_CMD_INJECT_FAILURE) to the sim, twice: it is idempotent, and a lost
        datagram should not lose it. Through the mailboxes, once, ahead of the next reply (in order with it)."""
        for _ in range(1 if self.via_box else 2):
            seq = self.seq
            self.seq = (seq + 1) & 0xFF
            buf = failure_frame(seq, self.sysid, self.compid, unit, failure_type)
            if self.via_box:
                self._ahead += buf
            else:
                self._send(buf)

    def resend_last(self) -> None:
        if self.last_reply is not None:
            self._reply(self.last_reply)

    def send_heartbeat(self) -> bytes:
        self.attach()
        self.mav.seq = self.seq
        self.seq = (self.seq + 1) & 0xFF
        buf = self.mav.heartbeat_encode(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_GENERIC, 0, 0, 0).pack(self.mav)
        self._send(buf)
        return buf

    def _send(self, buf: bytes) -> None:
        try:
            self.sock.sendto(buf, self.addr)
        except OSError:
            pass

    def close(self) -> None:
        self.detach()
        self.sock.close()
