"""The sim link's frame format, both ends (DESIGN.md section 3).

A sensor frame is SIM_STATE (truth, for logs only), then on the ticks they are due HIL_GPS (a GPS fix, its own
``time_usec``), BATTERY_STATUS (the battery monitor) and DISTANCE_SENSOR (the rangefinder), then HIL_SENSOR (the IMU,
every tick while the sim has one), then SCALED_PRESSURE (``time_boot_ms`` = sim time) in one datagram; the answer
is HIL_ACTUATOR_CONTROLS (``time_usec`` = that time, ``controls[0]`` = u, ``flags`` bit 0 = lockstep) or a
HEARTBEAT. These hot messages are framed and parsed by hand: MAVLink 2,
unsigned, pymavlink's CRC_EXTRA values, payload layouts and trailing-zero truncation, so the bytes are exactly
what pymavlink's ``encode().pack()`` gives (tests/unit/test_wire_simlink.py). A datagram the fast parsers do
not recognise (another message, MAVLink 1, a signed or corrupt frame) is the caller's to give to pymavlink.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator

from .dialect import MAV
from .framing import fixed_framer, frame_v2, split_spec, split_v2
from .instance import HOME_LAT_DEG, HOME_LON_DEG, SIM_SYSID

HIL_FLAG_LOCKSTEP = 1  # HIL_ACTUATOR_CONTROLS.flags bit 0

SIM_STATE = MAV.MAVLINK_MSG_ID_SIM_STATE
SCALED_PRESSURE = MAV.MAVLINK_MSG_ID_SCALED_PRESSURE
HIL_GPS = MAV.MAVLINK_MSG_ID_HIL_GPS
BATTERY_STATUS = MAV.MAVLINK_MSG_ID_BATTERY_STATUS
DISTANCE_SENSOR = MAV.MAVLINK_MSG_ID_DISTANCE_SENSOR
HIL_SENSOR = MAV.MAVLINK_MSG_ID_HIL_SENSOR
HIL_ACTUATOR_CONTROLS = MAV.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
HEARTBEAT = MAV.MAVLINK_MSG_ID_HEARTBEAT

_SS = MAV.MAVLink_sim_state_message
_SP = MAV.MAVLink_scaled_pressure_message
_ACT = MAV.MAVLink_hil_actuator_controls_message
_HB = MAV.MAVLink_heartbeat_message
_GPS = MAV.MAVLink_hil_gps_message
_BAT = MAV.MAVLink_battery_status_message
_RNG = MAV.MAVLink_distance_sensor_message
_IMU = MAV.MAVLink_hil_sensor_message
SIM_STATE_P = _SS.unpacker  # <21f2i, wire order
SCALED_PRESSURE_P = _SP.unpacker  # <Iffhh: time_boot_ms, press_abs, press_diff, temperature, temperature_press_diff
HIL_GPS_P = _GPS.unpacker  # <QiiiHHHhhhHBBBH: time_usec, lat, lon, alt, eph, epv, vel, vn, ve, vd, cog, fix, sats, ...
BATTERY_STATUS_P = _BAT.unpacker  # <iih10HhBBBbiB4HBI: consumed, energy, temperature, voltages[10], current, ...
DISTANCE_SENSOR_P = _RNG.unpacker  # <IHHHBBBBff4fB: time_boot_ms, min, max, current (cm), type, id, orientation, ...
HIL_SENSOR_P = _IMU.unpacker  # <Q13fIB: time_usec, xacc … zmag, abs_pressure, diff, pressure_alt, temp, fields, id
# HIL_SENSOR as the sim sends it, in one pack: the four pressure/temperature floats unused (0.0 is four zero bytes,
# so they are padding here) and id 0.
HIL_SENSOR_OUT = struct.Struct("<Q9f16xIB")
# HIL_SENSOR framed in one pack when fields_updated has a bit in its second byte and none above (every sensor's, 0x1FF):
# its last non-zero byte is then that one, where frame_v2's trimming ends the payload (62 bytes).
_IMU_FRAMER = fixed_framer(HIL_SENSOR, _IMU.crc_extra, struct.Struct("<Q9f16xH"))
# SIM_STATE and SCALED_PRESSURE framed in one pack each when the payload's last field ends in a non-zero byte (every
# tick in flight): SIM_STATE's zero fields as padding and its zero extensions (lat_int, lon_int) trimmed, so it ends
# with vd (84 bytes: vd's sign and exponent byte is zero only for +0.0 and the tiniest magnitudes); SCALED_PRESSURE
# without its zero extension (temperature_press_diff) and press_diff as padding, so it ends with the temperature (14
# bytes: its high byte is zero only from 0.00 to 2.55 °C). Otherwise frame_v2 trims them, as pymavlink does.
_SS_FRAMER = fixed_framer(SIM_STATE, _SS.crc_extra, struct.Struct("<f32xf12x3f16xf"))
_SS_VD_MIN = 2.0**-125  # float32 values with a zero top byte: [+0.0, 2**-125)
_SP_FRAMER = fixed_framer(SCALED_PRESSURE, _SP.crc_extra, struct.Struct("<If4xh"))
# HIL_SENSOR as the autopilot reads it: what the core's record takes (time_usec, the nine values, the low 16 bits of
# fields_updated: every sensor's bit, not bit 31's attitude reset), the four floats skipped as padding, id not read. It
# ends where the sim's trimmed payload ends (_IMU_FRAMER's), so split_v2 unpacks it in place.
HIL_SENSOR_IN = struct.Struct("<Q9f16xH")
# SIM_STATE as the autopilot reads it: alt and vd (the truth it logs), the rest padding (the frame goes to the tlog and
# the downlink as received).
SIM_STATE_IN = struct.Struct("<60xf16xf")
ACT_HEAD = struct.Struct("<QQf")  # time_usec, flags, controls[0]: the head of HIL_ACTUATOR_CONTROLS' payload
_SS_EXTRA, _SP_EXTRA, _ACT_EXTRA = _SS.crc_extra, _SP.crc_extra, _ACT.crc_extra
# HIL_ACTUATOR_CONTROLS framed in one pack when u's float32 ends in a non-zero byte (its sign and exponent's high bits:
# from 2**-125 up in size, and negative values), so no trailing zero is trimmed there; else frame_v2 trims.
_ACT_FRAMER = fixed_framer(HIL_ACTUATOR_CONTROLS, _ACT_EXTRA, ACT_HEAD)
_ACT_U_MIN = 1e-37
_GPS_EXTRA, _BAT_EXTRA, _RNG_EXTRA, _IMU_EXTRA = _GPS.crc_extra, _BAT.crc_extra, _RNG.crc_extra, _IMU.crc_extra
SS_ALT, SS_VD = 0, 1  # SIM_STATE_IN's fields
# Field indices in HIL_GPS's and BATTERY_STATUS's wire order (arrays flattened).
GPS_T, GPS_LAT, GPS_LON, GPS_ALT, GPS_EPH, GPS_EPV, GPS_FIX, GPS_SATS = 0, 1, 2, 3, 4, 5, 11, 12
BAT_CONSUMED, BAT_CELLS, BAT_CURRENT = 0, 3, 13  # voltages[10] at 3..12
RNG_T, RNG_MIN, RNG_MAX, RNG_CUR = 0, 1, 2, 3  # DISTANCE_SENSOR's, in cm
IMU_T, IMU_FIELDS = 0, 10  # HIL_SENSOR_IN's time_usec and fields_updated; xacc … zmag at 1..9
RNG_ORIENT_DOWN = MAV.MAV_SENSOR_ROTATION_PITCH_270  # a downward-facing sensor (MAV_SENSOR_ORIENTATION)
UINT16_MAX, INT16_MAX = 65535, 32767
MAX_CELLS = 10  # BATTERY_STATUS.voltages

# What each end's fast parser takes, for split_v2: {msgid: split_spec(CRC_EXTRA, full payload length, struct)}
SENSOR_MSGS = {
    SIM_STATE: split_spec(_SS.crc_extra, SIM_STATE_P.size, SIM_STATE_IN),
    SCALED_PRESSURE: split_spec(_SP.crc_extra, SCALED_PRESSURE_P.size, SCALED_PRESSURE_P),
    HIL_GPS: split_spec(_GPS.crc_extra, HIL_GPS_P.size, HIL_GPS_P),
    BATTERY_STATUS: split_spec(_BAT.crc_extra, BATTERY_STATUS_P.size, BATTERY_STATUS_P),
    DISTANCE_SENSOR: split_spec(_RNG.crc_extra, DISTANCE_SENSOR_P.size, DISTANCE_SENSOR_P),
    HIL_SENSOR: split_spec(_IMU.crc_extra, HIL_SENSOR_P.size, HIL_SENSOR_IN),
}
REPLY_MSGS = {
    HIL_ACTUATOR_CONTROLS: split_spec(_ACT.crc_extra, _ACT.unpacker.size, ACT_HEAD),
    HEARTBEAT: split_spec(_HB.crc_extra, _HB.unpacker.size, _HB.unpacker),
}


def failure_frame(seq: int, sysid: int, compid: int, unit: int, failure_type: int) -> bytes:
    """COMMAND_LONG(MAV_CMD_INJECT_FAILURE, param1 = FAILURE_UNIT, param2 = FAILURE_TYPE, param3 = 0: every
    instance) to the sim: the autopilot forwards an injection so that the fault happens in the sensor."""
    mav = MAV.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    msg = mav.command_long_encode(SIM_SYSID, 1, MAV.MAV_CMD_INJECT_FAILURE, 0, unit, failure_type, 0, 0, 0, 0, 0)
    return bytes(msg.pack(mav))


def actuator_frame(seq: int, sysid: int, compid: int, time_usec: int, u: float, lockstep: bool) -> bytes:
    """HIL_ACTUATOR_CONTROLS(time_usec, controls = [u, 0 × 15], mode 0, flags), as pymavlink would pack it; a
    non-finite u is sent as 0."""
    # The rest of the payload (controls[1:], mode) is zeros, which framing trims: it is left out from the start.
    flags = HIL_FLAG_LOCKSTEP if lockstep else 0
    if _ACT_U_MIN <= abs(u) < math.inf:  # u's last byte is not zero: nothing to trim, one pack (every tick in flight)
        return _ACT_FRAMER(seq, sysid, compid, int(time_usec), flags, u)
    payload = ACT_HEAD.pack(int(time_usec), flags, u if math.isfinite(u) else 0.0)
    return frame_v2(seq, sysid, compid, HIL_ACTUATOR_CONTROLS, _ACT_EXTRA, payload)


def hil_gps_payload(time_usec: int, fix_type: int, lat_e7: int, lon_e7: int, alt_mm: int, eph: int, epv: int,
                    satellites: int) -> bytes:  # fmt: skip
    """HIL_GPS's payload: the fix, ground speed and course unknown (UINT16_MAX), no NED velocity (the receiver
    model reports position only), id 0, yaw 0; the fields of ``hil_gps_encode(time_usec, fix_type, lat, lon, alt,
    eph, epv, 65535, 0, 0, 0, 65535, satellites)``."""
    return HIL_GPS_P.pack(
        time_usec, lat_e7, lon_e7, alt_mm, eph, epv, UINT16_MAX, 0, 0, 0, UINT16_MAX, fix_type, satellites, 0, 0
    )


def battery_payload(voltage_v: float, current_a: float, consumed_mah: float, remaining_pct: int, cells: int) -> bytes:
    """BATTERY_STATUS's payload for a LiPo pack of ``cells`` equal cells powering everything (id 0, function ALL,
    type LIPO): each cell's voltage in mV (the rest UINT16_MAX, MAVLink common.xml), current in cA, consumed mAh;
    energy, temperature and time remaining unknown."""
    n = min(max(cells, 1), MAX_CELLS)
    cell_mv = min(int(round(voltage_v * 1000.0 / n)), UINT16_MAX - 1)
    current_ca = min(max(int(round(current_a * 100.0)), -1), INT16_MAX)
    return BATTERY_STATUS_P.pack(
        int(round(consumed_mah)), -1, INT16_MAX, *([cell_mv] * n + [UINT16_MAX] * (MAX_CELLS - n)), current_ca,
        0, MAV.MAV_BATTERY_FUNCTION_ALL, MAV.MAV_BATTERY_TYPE_LIPO, remaining_pct, 0, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip


def distance_payload(time_ms: int, distance_m: float, min_m: float, max_m: float, noise_m: float) -> bytes:
    """DISTANCE_SENSOR's payload for a downward laser rangefinder (id 0): distances in cm, the covariance in cm²
    (255: unknown), fields of view and quaternion unknown (0), signal quality unknown (0). A reading out of range
    (``distance_m`` NaN) is sent as ``max_distance`` + 1 cm: MAVLink common.xml's DISTANCE_SENSOR and ArduPilot's
    MAVLink rangefinder treat a distance outside [min_distance, max_distance] as no valid reading."""
    max_cm = int(round(max_m * 100.0))
    cur_cm = max_cm + 1 if not math.isfinite(distance_m) else min(max(int(round(distance_m * 100.0)), 0), max_cm)
    cov = min(int(round((noise_m * 100.0) ** 2)), 254)
    return DISTANCE_SENSOR_P.pack(
        time_ms & 0xFFFFFFFF, int(round(min_m * 100.0)), max_cm, cur_cm, MAV.MAV_DISTANCE_SENSOR_LASER, 0,
        RNG_ORIENT_DOWN, cov, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0,
    )  # fmt: skip


def hil_sensor_payload(time_usec: int, imu: tuple) -> bytes:
    """HIL_SENSOR's payload: ``imu`` is (xacc, yacc, zacc, xgyro, ygyro, zgyro, xmag, ymag, zmag, fields_updated)
    (m/s², rad/s, gauss, body FRD); abs_pressure, diff_pressure, pressure_alt and temperature 0 and their bits clear
    (the barometer stays in SCALED_PRESSURE), id 0: the fields of ``hil_sensor_encode(time_usec, *imu[:9], 0, 0, 0,
    0, imu[9], 0)``."""
    return HIL_SENSOR_OUT.pack(time_usec, *imu, 0)


def distance_m(v: tuple) -> tuple[float, float, float]:
    """A DISTANCE_SENSOR's (wire order) (distance, min, max) in m, the distance NaN when outside its own
    [min, max] (no valid reading)."""
    cur, lo, hi = v[RNG_CUR], v[RNG_MIN], v[RNG_MAX]
    return (math.nan if cur < lo or cur > hi else cur / 100.0), lo / 100.0, hi / 100.0


def _sim_state_payload(zacc: float, alt_amsl_m: float, vd: float) -> bytes:
    """SIM_STATE's whole payload (frame_v2 trims it): level, at home, only zacc, alt and vd set."""
    # fmt: off
    return SIM_STATE_P.pack(
        1.0, 0.0, 0.0, 0.0,  # q1..q4: level
        0.0, 0.0, 0.0,  # roll, pitch, yaw
        0.0, 0.0, zacc,  # xacc, yacc, zacc
        0.0, 0.0, 0.0,  # xgyro, ygyro, zgyro
        HOME_LAT_DEG, HOME_LON_DEG, alt_amsl_m,  # lat, lon, alt
        0.0, 0.0,  # std_dev_horz, std_dev_vert
        0.0, 0.0, vd,  # vn, ve, vd
        0, 0,  # lat_int, lon_int
    )
    # fmt: on


class SimCodec:
    """The sim's end: its sequence number, the sensor frame it sends, the replies it parses (fast, else with
    pymavlink's robust parser)."""

    def __init__(self, sysid: int = SIM_SYSID, compid: int = 1) -> None:
        self.sysid, self.compid = sysid, compid
        self.seq = 0  # MAVLink sequence number, one per message sent
        self.inp = MAV.MAVLink(None)
        self.inp.robust_parsing = True
        self.fast_rx = 0
        self.slow_rx = 0

    def sensor_frame(
        self,
        time_ms: int,
        press_hpa: float,
        temp_c: float,
        alt_amsl_m: float,
        climb_mps: float,
        accel_mps2: float,
        gps: bytes | None = None,
        battery: bytes | None = None,
        rng: bytes | None = None,
        imu: tuple[int, tuple] | None = None,
    ) -> bytes:
        """``SIM_STATE (truth) [+ HIL_GPS] [+ BATTERY_STATUS] [+ DISTANCE_SENSOR] [+ HIL_SENSOR] + SCALED_PRESSURE``
        in one datagram; SCALED_PRESSURE ends the frame. ``gps``, ``battery``, ``rng`` and ``imu`` are payloads from
        :func:`hil_gps_payload`, :func:`battery_payload` and :func:`distance_payload`; ``imu`` is (time_usec, the
        fields :func:`hil_sensor_payload` takes), framed in one pack when its fields_updated allows (_IMU_FRAMER).

        The same fields as ``sim_state_encode(1, 0, 0, 0, 0, 0, 0, 0, 0, -(a + g), 0, 0, 0, lat, lon, alt, 0, 0,
        0, 0, -climb)`` and ``scaled_pressure_encode(time_ms, press, 0, round(temp * 100))``."""
        seq = self.seq
        sysid, compid = self.sysid, self.compid
        zacc, vd = -(accel_mps2 + 9.81), -climb_mps  # body z down: -g at rest
        if not 0.0 <= vd < _SS_VD_MIN:  # (-0.0 too: it takes frame_v2's way, which gives the same bytes)
            out = _SS_FRAMER(seq, sysid, compid, 1.0, zacc, HOME_LAT_DEG, HOME_LON_DEG, alt_amsl_m, vd)
        else:
            out = frame_v2(seq, sysid, compid, SIM_STATE, _SS_EXTRA, _sim_state_payload(zacc, alt_amsl_m, vd))
        if gps is not None:
            seq = (seq + 1) & 0xFF
            out += frame_v2(seq, sysid, compid, HIL_GPS, _GPS_EXTRA, gps)
        if battery is not None:
            seq = (seq + 1) & 0xFF
            out += frame_v2(seq, sysid, compid, BATTERY_STATUS, _BAT_EXTRA, battery)
        if rng is not None:
            seq = (seq + 1) & 0xFF
            out += frame_v2(seq, sysid, compid, DISTANCE_SENSOR, _RNG_EXTRA, rng)
        if imu is not None:
            seq = (seq + 1) & 0xFF
            t_us, row = imu
            if 0x100 <= row[9] <= 0xFFFF:  # the payload ends in fields_updated's second byte (_IMU_FRAMER)
                out += _IMU_FRAMER(seq, sysid, compid, t_us, *row)
            else:
                out += frame_v2(seq, sysid, compid, HIL_SENSOR, _IMU_EXTRA, hil_sensor_payload(t_us, row))
        seq = (seq + 1) & 0xFF
        self.seq = (seq + 1) & 0xFF
        temp_cdeg = int(round(temp_c * 100.0))
        if temp_cdeg >= 0x100 or temp_cdeg < 0:  # its high byte is not zero
            return out + _SP_FRAMER(seq, sysid, compid, time_ms, press_hpa, temp_cdeg)
        sp = SCALED_PRESSURE_P.pack(time_ms, press_hpa, 0.0, temp_cdeg, 0)
        return out + frame_v2(seq, sysid, compid, SCALED_PRESSURE, _SP_EXTRA, sp)

    def parse(self, data: bytes, checked: bool = True) -> list:
        """[("actuator", time_usec, u), ("heartbeat", 0, 0.0) or ("failure", unit, type)] for the messages in
        ``data``; a failure is MAV_CMD_INJECT_FAILURE in a COMMAND_LONG, forwarded by the autopilot. ``checked``:
        see :func:`~autopilot.wire.framing.split_v2`."""
        frames = split_v2(data, REPLY_MSGS, checked)
        if frames is not None:
            self.fast_rx += 1
            out = []
            for msgid, fields, _s, _e in frames:
                if msgid == HIL_ACTUATOR_CONTROLS:
                    t_us, _flags, u = fields
                    out.append(("actuator", t_us, u))
                else:
                    out.append(("heartbeat", 0, 0.0))
            return out
        self.slow_rx += 1
        return list(self._parse_slow(data))

    def _parse_slow(self, data: bytes) -> Iterator[tuple[str, int, float]]:
        try:
            msgs = self.inp.parse_buffer(data) or []
        except Exception:
            self.inp = MAV.MAVLink(None)
            self.inp.robust_parsing = True
            return
        for m in msgs:
            t = m.get_type()
            if t == "HIL_ACTUATOR_CONTROLS":
                yield "actuator", m.time_usec, float(m.controls[0])
            elif t == "HEARTBEAT":
                yield "heartbeat", 0, 0.0
            elif t == "COMMAND_LONG" and m.command == MAV.MAV_CMD_INJECT_FAILURE:
                yield "failure", int(m.param1), float(m.param2)  # (kind, FAILURE_UNIT, FAILURE_TYPE)
