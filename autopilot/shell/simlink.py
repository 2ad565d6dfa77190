"""The autopilot's end of the sim link (DESIGN.md section 3).

The autopilot sends to the sim's fixed port (HEARTBEAT first, repeated until sensor frames arrive); the
sim answers the latest sender. A sensor frame is SIM_STATE (truth, for logs only) followed by
SCALED_PRESSURE, whose ``time_boot_ms`` is the sim time the frame belongs to. Our answer is
HIL_ACTUATOR_CONTROLS with ``time_usec`` = that time, ``controls[0]`` = u and ``flags`` bit 0 = lockstep.
"""

from __future__ import annotations

import math
import socket
from dataclasses import dataclass

from .mav import MAV, codec, parse_all

HIL_FLAG_LOCKSTEP = 1


@dataclass(frozen=True)
class SensorFrame:
    time_ms: int
    press_hpa: float
    temp_c: float
    truth_alt_m: float
    truth_climb_mps: float
    raw: tuple  # the frame's messages as received, for the tlog


class SimLink:
    def __init__(self, host: str, port: int, sysid: int) -> None:
        self.addr = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if host.startswith("127.") else "0.0.0.0", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.setblocking(False)
        self.parser = codec(0)
        self.mav = codec(sysid)
        self._truth: tuple[float, float, object] | None = None
        self.frames_rx = 0
        self.bad_rx = 0
        self.last_reply: bytes | None = None

    def fileno(self) -> int:
        return self.sock.fileno()

    def read_frames(self) -> list[SensorFrame]:
        frames = []
        while True:
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return frames
            except OSError:
                return frames
            for msg in parse_all(self.parser, data):
                t = msg.get_type()
                if t == "SIM_STATE":
                    self._truth = (msg.alt, -msg.vd, msg)
                elif t == "SCALED_PRESSURE":
                    alt, climb, truth_msg = self._truth if self._truth else (math.nan, math.nan, None)
                    raw = (truth_msg, msg) if truth_msg is not None else (msg,)
                    frames.append(SensorFrame(msg.time_boot_ms, msg.press_abs, msg.temperature / 100.0, alt, climb, raw))
                    self._truth = None
                    self.frames_rx += 1

    def send_actuator(self, time_usec: int, u: float, lockstep: bool) -> bytes:
        controls = [u if math.isfinite(u) else 0.0] + [0.0] * 15
        buf = self.mav.hil_actuator_controls_encode(time_usec, controls, 0, HIL_FLAG_LOCKSTEP if lockstep else 0).pack(self.mav)
        self.last_reply = buf
        self._send(buf)
        return buf

    def resend_last(self) -> None:
        if self.last_reply is not None:
            self._send(self.last_reply)

    def send_heartbeat(self) -> bytes:
        buf = self.mav.heartbeat_encode(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_GENERIC, 0, 0, 0).pack(self.mav)
        self._send(buf)
        return buf

    def _send(self, buf: bytes) -> None:
        try:
            self.sock.sendto(buf, self.addr)
        except OSError:
            pass

    def close(self) -> None:
        self.sock.close()
