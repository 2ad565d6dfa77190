"""The sim's MAVLink codec for the two hot sim-link messages.

The sensor frame (SIM_STATE + SCALED_PRESSURE in one datagram) is framed by hand, and the autopilot's
HIL_ACTUATOR_CONTROLS / HEARTBEAT are parsed by hand: MAVLink 2, unsigned, with pymavlink's CRC_EXTRA values,
payload layouts and trailing-zero truncation, so the bytes are exactly what pymavlink's ``encode().pack()``
gives (tests/unit/test_sim_framer.py checks them byte for byte). Per lockstep step this replaces about 25 µs of
pymavlink object building and byte-wise parsing with a few ``struct`` calls. Anything the fast parser does not
recognise (another message, MAVLink 1, a signed or corrupt frame) goes to pymavlink's robust parser as before.
"""

from __future__ import annotations

import os
import struct

os.environ.setdefault("MAVLINK20", "1")

from fastcrc import crc16  # noqa: E402  (pymavlink's own dependency: the same CRC-16/MCRF4XX)
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594

STX_V2 = 0xFD
HEADER = struct.Struct("<BBBBBBBHB")  # STX, len, incompat, compat, seq, sysid, compid, msgid (24 bit)
HEADER_LEN = 10
CRC = struct.Struct("<H")
_mcrf4xx = crc16.mcrf4xx

# msgid: (CRC_EXTRA, full payload length), from pymavlink's dialect so they cannot drift.
SIM_STATE = mavlink.MAVLINK_MSG_ID_SIM_STATE
SCALED_PRESSURE = mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE
HIL_ACTUATOR_CONTROLS = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_SIM_STATE_P = mavlink.MAVLink_sim_state_message.unpacker  # <21f2i
_SCALED_PRESSURE_P = mavlink.MAVLink_scaled_pressure_message.unpacker  # <Iffhh
_ACT_FULL = mavlink.MAVLink_hil_actuator_controls_message.unpacker.size  # <QQ16fB
_ACT_HEAD = struct.Struct("<QQf")  # time_usec, flags, controls[0]: the first 20 bytes of the payload
_IN = {
    HIL_ACTUATOR_CONTROLS: (mavlink.MAVLink_hil_actuator_controls_message.crc_extra, _ACT_FULL),
    HEARTBEAT: (mavlink.MAVLink_heartbeat_message.crc_extra, mavlink.MAVLink_heartbeat_message.unpacker.size),
}
_SIM_STATE_EXTRA = mavlink.MAVLink_sim_state_message.crc_extra
_SCALED_PRESSURE_EXTRA = mavlink.MAVLink_scaled_pressure_message.crc_extra


def frame_v2(seq: int, sysid: int, compid: int, msgid: int, crc_extra: int, payload: bytes) -> bytes:
    """One unsigned MAVLink 2 frame, exactly as pymavlink packs it (trailing zero bytes of the payload dropped)."""
    payload = payload.rstrip(b"\0") or payload[:1]
    body = HEADER.pack(STX_V2, len(payload), 0, 0, seq, sysid, compid, msgid & 0xFFFF, msgid >> 16) + payload
    return body + CRC.pack(_mcrf4xx(body[1:] + bytes((crc_extra,)), 0xFFFF))


def split_v2(data: bytes, known: dict[int, tuple[int, int]]):
    """[(msgid, payload, start, end)] for a datagram made only of valid unsigned MAVLink 2 frames of ``known``
    message ids ({msgid: (crc_extra, full payload length)}), else None (the caller falls back to pymavlink)."""
    out = []
    off, n = 0, len(data)
    while off < n:
        if n - off < HEADER_LEN + 2 or data[off] != STX_V2 or data[off + 2] != 0:
            return None
        plen = data[off + 1]
        end = off + HEADER_LEN + plen + 2
        msgid = data[off + 7] | (data[off + 8] << 8) | (data[off + 9] << 16)
        spec = known.get(msgid)
        if end > n or spec is None or plen > spec[1]:
            return None
        if _mcrf4xx(data[off + 1 : end - 2] + bytes((spec[0],)), 0xFFFF) != (data[end - 2] | (data[end - 1] << 8)):
            return None
        out.append((msgid, data[off + HEADER_LEN : end - 2], off, end))
        off = end
    return out


class SimCodec:
    def __init__(self, sysid: int = 250, compid: int = 1) -> None:
        self.sysid, self.compid = sysid, compid
        self.seq = 0  # MAVLink sequence number, one per message sent
        self.inp = mavlink.MAVLink(None)
        self.inp.robust_parsing = True
        self.fast_rx = 0
        self.slow_rx = 0

    def sensor_frame(
        self, time_ms: int, press_hpa: float, temp_c: float, alt_amsl_m: float, climb_mps: float, accel_mps2: float
    ) -> bytes:
        """SIM_STATE (truth) + SCALED_PRESSURE in one datagram; SCALED_PRESSURE ends the frame.

        The same fields as ``sim_state_encode(1, 0, 0, 0, 0, 0, 0, 0, 0, -(a + g), 0, 0, 0, lat, lon, alt, 0, 0,
        0, 0, -climb)`` and ``scaled_pressure_encode(time_ms, press, 0, round(temp * 100))``."""
        seq = self.seq
        self.seq = (seq + 2) & 0xFF
        st = _SIM_STATE_P.pack(
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            -(accel_mps2 + 9.81),
            0.0,
            0.0,
            0.0,
            HOME_LAT_DEG,
            HOME_LON_DEG,
            alt_amsl_m,
            0.0,
            0.0,
            0.0,
            0.0,
            -climb_mps,
            0,
            0,
        )
        sp = _SCALED_PRESSURE_P.pack(time_ms, press_hpa, 0.0, int(round(temp_c * 100.0)), 0)
        return frame_v2(seq, self.sysid, self.compid, SIM_STATE, _SIM_STATE_EXTRA, st) + frame_v2(
            (seq + 1) & 0xFF, self.sysid, self.compid, SCALED_PRESSURE, _SCALED_PRESSURE_EXTRA, sp
        )

    def parse(self, data: bytes) -> list:
        """[("actuator", time_usec, u) or ("heartbeat", 0, 0.0)] for the messages in ``data``."""
        frames = split_v2(data, _IN)
        if frames is not None:
            self.fast_rx += 1
            out = []
            for msgid, payload, _s, _e in frames:
                if msgid == HIL_ACTUATOR_CONTROLS:
                    if len(payload) < 20:
                        payload = payload + bytes(20 - len(payload))
                    t_us, _flags, u = _ACT_HEAD.unpack_from(payload)
                    out.append(("actuator", t_us, u))
                else:
                    out.append(("heartbeat", 0, 0.0))
            return out
        self.slow_rx += 1
        return list(self._parse_slow(data))

    def _parse_slow(self, data: bytes):
        try:
            msgs = self.inp.parse_buffer(data) or []
        except Exception:
            self.inp = mavlink.MAVLink(None)
            self.inp.robust_parsing = True
            return
        for m in msgs:
            t = m.get_type()
            if t == "HIL_ACTUATOR_CONTROLS":
                yield "actuator", m.time_usec, float(m.controls[0])
            elif t == "HEARTBEAT":
                yield "heartbeat", 0, 0.0
