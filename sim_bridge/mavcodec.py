"""The sim's MAVLink codec for the two hot sim-link messages, built on pymavlink."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594


class SimCodec:
    def __init__(self, sysid: int = 250, compid: int = 1) -> None:
        self.out = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.inp = mavlink.MAVLink(None)
        self.inp.robust_parsing = True

    def sensor_frame(self, time_ms: int, press_hpa: float, temp_c: float, alt_amsl_m: float, climb_mps: float,
                     accel_mps2: float) -> bytes:
        """SIM_STATE (truth) + SCALED_PRESSURE in one datagram; SCALED_PRESSURE ends the frame."""
        st = self.out.sim_state_encode(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -(accel_mps2 + 9.81), 0.0, 0.0, 0.0,
                                       HOME_LAT_DEG, HOME_LON_DEG, alt_amsl_m, 0.0, 0.0, 0.0, 0.0, -climb_mps)
        sp = self.out.scaled_pressure_encode(time_ms, press_hpa, 0.0, int(round(temp_c * 100.0)))
        return st.pack(self.out) + sp.pack(self.out)

    def parse(self, data: bytes):
        """Yield ("actuator", time_usec, u) or ("heartbeat", 0, 0.0) for the messages in ``data``."""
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
