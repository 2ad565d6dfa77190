"""Telemetry: how each streamed message is built from the vehicle's state, its default rate, and the
interval bookkeeping behind SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM (MAVLink 'Message Interval' service).

Rates run on vehicle time. Messages also written to the .tlog at ``log_rate_hz`` carry the controller and
estimator internals (estimate, setpoint, PID terms, innovation) so one log holds the whole flight.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Callable

from . import units
from .mav import MAV

if TYPE_CHECKING:  # pragma: no cover
    from .vehicle import Vehicle

HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594

# Default GCS stream rates (Hz, vehicle time). 0 = only on request.
DEFAULT_RATES_HZ: dict[str, float] = {
    "SYS_STATUS": 2.0,
    "GLOBAL_POSITION_INT": 10.0,
    "LOCAL_POSITION_NED": 10.0,
    "ALTITUDE": 10.0,
    "ATTITUDE": 4.0,
    "VFR_HUD": 4.0,
    "EXTENDED_SYS_STATE": 2.0,
    "HOME_POSITION": 0.5,
    "SYSTEM_TIME": 2.0,
    "SERVO_OUTPUT_RAW": 4.0,
    "SCALED_PRESSURE": 4.0,
    "PID_TUNING": 4.0,
    "ESTIMATOR_STATUS": 2.0,
    "POSITION_TARGET_LOCAL_NED": 4.0,
    "SIM_STATE": 10.0,  # SITL only: the sim's truth, forwarded for tests and logs (never used in control)
    "AUTOPILOT_VERSION": 0.0,
}

# Messages written to the tlog at the log rate regardless of GCS rates (controller/estimator internals).
LOG_STREAMS = ("LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED", "PID_TUNING", "ALTITUDE", "ESTIMATOR_STATUS")

# REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) mapped onto our messages, as ArduPilot groups them.
DATA_STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    MAV.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "EXTENDED_SYS_STATE", "SYSTEM_TIME"),
    MAV.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    MAV.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE", "PID_TUNING"),
    MAV.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    MAV.MAV_DATA_STREAM_EXTRA3: ("ALTITUDE", "ESTIMATOR_STATUS", "SCALED_PRESSURE"),
    MAV.MAV_DATA_STREAM_RAW_SENSORS: ("SCALED_PRESSURE",),
    MAV.MAV_DATA_STREAM_RAW_CONTROLLER: ("SERVO_OUTPUT_RAW", "POSITION_TARGET_LOCAL_NED"),
    MAV.MAV_DATA_STREAM_RC_CHANNELS: ("SERVO_OUTPUT_RAW",),
}

SENSORS = (MAV.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | MAV.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | MAV.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | MAV.MAV_SYS_STATUS_PREARM_CHECK)


def msg_id(name: str) -> int | None:
    return getattr(MAV, f"MAVLINK_MSG_ID_{name}", None)


class Streams:
    """Per-message intervals. ``due(t)`` lists the names whose time has come on vehicle time ``t``."""

    def __init__(self, defaults: dict[str, float] | None = None) -> None:
        self.defaults = dict(defaults or DEFAULT_RATES_HZ)
        self.rates_hz = dict(self.defaults)
        self._next_s: dict[str, float] = {n: 0.0 for n in self.rates_hz}
        self._earliest_s = 0.0  # no stream is due before this: most ticks return at once

    def set_rate(self, name: str, rate_hz: float) -> None:
        self.rates_hz[name] = max(0.0, rate_hz)
        self._next_s[name] = 0.0
        self._earliest_s = 0.0

    def reset_to_default(self, name: str) -> None:
        self.set_rate(name, self.defaults.get(name, 0.0))

    def interval_us(self, name: str) -> int:
        r = self.rates_hz.get(name, 0.0)
        return int(1e6 / r) if r > 0 else -1

    def due(self, t_s: float) -> list[str]:
        if t_s + 1e-9 < self._earliest_s:
            return []
        out = []
        earliest = float("inf")
        for name, rate in self.rates_hz.items():
            if rate <= 0.0:
                continue
            nxt = self._next_s[name]
            if t_s + 1e-9 >= nxt:
                period = 1.0 / rate
                nxt = self._next_s[name] = t_s + period if t_s - nxt > period else nxt + period
                out.append(name)
            earliest = min(earliest, nxt)
        self._earliest_s = earliest
        return out

    def restart(self) -> None:
        for n in self._next_s:
            self._next_s[n] = 0.0
        self._earliest_s = 0.0


class Builder:
    """Builds each telemetry message from the vehicle; ``build(name)`` returns None for unknown names."""

    def __init__(self, vehicle: "Vehicle") -> None:
        self.v = vehicle
        self._table: dict[str, Callable] = {
            "HEARTBEAT": self.heartbeat,
            "SYS_STATUS": self.sys_status,
            "GLOBAL_POSITION_INT": self.global_position_int,
            "LOCAL_POSITION_NED": self.local_position_ned,
            "ALTITUDE": self.altitude,
            "ATTITUDE": self.attitude,
            "VFR_HUD": self.vfr_hud,
            "EXTENDED_SYS_STATE": self.extended_sys_state,
            "HOME_POSITION": self.home_position,
            "SYSTEM_TIME": self.system_time,
            "SERVO_OUTPUT_RAW": self.servo_output_raw,
            "SCALED_PRESSURE": self.scaled_pressure,
            "PID_TUNING": self.pid_tuning,
            "ESTIMATOR_STATUS": self.estimator_status,
            "POSITION_TARGET_LOCAL_NED": self.position_target,
            "AUTOPILOT_VERSION": self.autopilot_version,
            "SIM_STATE": self.sim_state,
        }

    def build(self, name: str):
        fn = self._table.get(name)
        return fn() if fn else None

    # -- helpers ---------------------------------------------------------------------------------------
    @property
    def _ms(self) -> int:
        return units.s_to_ms_u32(self.v.vehicle_time_s)

    @property
    def _home_amsl_m(self) -> float:
        h = self.v.core.home_amsl_m
        return h if math.isfinite(h) else 0.0

    # -- messages ------------------------------------------------------------------------------------
    def heartbeat(self):
        core = self.v.core
        base = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV.MAV_MODE_FLAG_GUIDED_ENABLED | MAV.MAV_MODE_FLAG_STABILIZE_ENABLED
        if core.armed:
            base |= MAV.MAV_MODE_FLAG_SAFETY_ARMED
        return self.v.mav.heartbeat_encode(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_GENERIC, base, int(core.mode),
                                           self.v.system_status())

    def sys_status(self):
        v = self.v
        # No geofence: reported "not breached" (healthy, not present), as ArduPilot does; MAVProxy says
        # "fence breach" when the bit is clear.
        healthy = SENSORS | MAV.MAV_SYS_STATUS_GEOFENCE
        if not v.core.baro_fresh or "baro" in v.core.failsafes:
            healthy &= ~MAV.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        if v.core.failsafes:
            healthy &= ~MAV.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        if v.core.prearm_failures():
            healthy &= ~MAV.MAV_SYS_STATUS_PREARM_CHECK
        st = v.stats
        return v.mav.sys_status_encode(SENSORS, SENSORS, healthy, st.summary_load(), 16000, -1, -1,
                                       0, 0, min(st.missed, 65535), min(st.dt_clamps, 65535),
                                       min(st.overruns, 65535), min(v.core.kf.rejected_count, 65535))

    def global_position_int(self):
        est = self.v.core.estimate
        alt = est.alt_m
        return self.v.mav.global_position_int_encode(
            self._ms, units.deg_to_e7(HOME_LAT_DEG), units.deg_to_e7(HOME_LON_DEG),
            units.m_to_mm(self._home_amsl_m + alt), units.m_to_mm(alt), 0, 0,
            units.mps_to_cms_i16(units.up_to_ned_z(est.climb_mps)), 65535)

    def local_position_ned(self):
        est = self.v.core.estimate
        return self.v.mav.local_position_ned_encode(self._ms, 0.0, 0.0, units.up_to_ned_z(est.alt_m), 0.0, 0.0,
                                                    units.up_to_ned_z(est.climb_mps))

    def altitude(self):
        v = self.v
        est = v.core.estimate
        baro = v.last_out.baro_alt_m if v.last_out is not None else math.nan
        home = self._home_amsl_m
        # monotonic: raw barometric altitude above home; local and relative: the estimate.
        return v.mav.altitude_encode(units.s_to_us(v.vehicle_time_s), baro if math.isfinite(baro) else est.alt_m,
                                     home + est.alt_m, est.alt_m, est.alt_m, math.nan, math.nan)

    def attitude(self):
        return self.v.mav.attitude_encode(self._ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def vfr_hud(self):
        core = self.v.core
        est = core.estimate
        throttle = int(round(100.0 * min(max(core.u / core.model.u_max, 0.0), 1.0)))
        return self.v.mav.vfr_hud_encode(0.0, 0.0, 0, throttle, self._home_amsl_m + est.alt_m, est.climb_mps)

    def extended_sys_state(self):
        return self.v.mav.extended_sys_state_encode(MAV.MAV_VTOL_STATE_UNDEFINED, int(self.v.core.state))

    def home_position(self):
        lat, lon = units.deg_to_e7(HOME_LAT_DEG), units.deg_to_e7(HOME_LON_DEG)
        return self.v.mav.home_position_encode(lat, lon, units.m_to_mm(self._home_amsl_m), 0.0, 0.0, 0.0,
                                               [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, units.s_to_us(self.v.vehicle_time_s))

    def system_time(self):
        return self.v.mav.system_time_encode(int(time.time() * 1e6), self._ms)

    def servo_output_raw(self):
        core = self.v.core
        pwm = units.motor_to_pwm(core.u, core.model.u_max)
        return self.v.mav.servo_output_raw_encode(units.s_to_us(self.v.vehicle_time_s) & 0xFFFFFFFF, 0,
                                                  pwm, pwm, pwm, pwm, 0, 0, 0, 0)

    def scaled_pressure(self):
        f = self.v.last_frame
        press, temp = (f.press_hpa, f.temp_c) if f is not None else (0.0, 0.0)
        return self.v.mav.scaled_pressure_encode(self._ms, press, 0.0, int(round(temp * 100)) if math.isfinite(temp) else 0)

    def pid_tuning(self):
        out = self.v.last_out
        t = out.terms if out is not None else None
        if t is None or not t.valid:
            return self.v.mav.pid_tuning_encode(MAV.PID_TUNING_ACCZ, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        # desired: commanded acceleration; achieved: the estimate's climb-rate error (what the D term sees).
        return self.v.mav.pid_tuning_encode(MAV.PID_TUNING_ACCZ, t.accel_cmd_mps2, t.err_alt_m, t.ff_mps2,
                                            t.p_mps2, t.i_mps2, t.d_mps2)

    def estimator_status(self):
        v = self.v
        est = v.core.estimate
        st = v.last_out.est_status if v.last_out is not None else None
        flags = MAV.ESTIMATOR_VELOCITY_VERT | MAV.ESTIMATOR_POS_VERT_ABS | MAV.ESTIMATOR_POS_VERT_AGL if est.valid else 0
        ratio = float(st.test_ratio) if st is not None and math.isfinite(st.test_ratio) else 0.0
        innov = float(st.innovation_m) if st is not None and math.isfinite(st.innovation_m) else 0.0
        # vel_ratio: innovation in metres (our one aiding source); pos_vert_ratio: gate test ratio.
        return v.mav.estimator_status_encode(units.s_to_us(v.vehicle_time_s), flags, innov, 0.0, ratio, 0.0, 0.0, 0.0,
                                             0.0, math.sqrt(max(est.var_alt_m2, 0.0)))

    def position_target(self):
        out = self.v.last_out
        sp = out.setpoint if out is not None else None
        alt, climb, acc = (sp.alt_m, sp.climb_mps, sp.accel_mps2) if sp is not None else (0.0, 0.0, 0.0)
        mask = 0b0000_1001_1011_011  # x, y, vx, vy, afx, afy, yaw, yaw rate ignored
        return self.v.mav.position_target_local_ned_encode(self._ms, MAV.MAV_FRAME_LOCAL_NED, mask, 0.0, 0.0,
                                                           units.up_to_ned_z(alt), 0.0, 0.0, units.up_to_ned_z(climb),
                                                           0.0, 0.0, units.up_to_ned_z(acc), 0.0, 0.0)

    def autopilot_version(self):
        caps = (MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        from autopilot import __version__

        major, minor, patch = (int(x) for x in __version__.split(".")[:3])
        sw = (major << 24) | (minor << 16) | (patch << 8) | 0xFF  # FIRMWARE_VERSION_TYPE_OFFICIAL
        uid = 0x5654_4F4C_0000_0000 | self.v.sysid
        return self.v.mav.autopilot_version_encode(caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid)

    def sim_state(self):
        f = self.v.last_frame
        if f is None or len(f.raw) < 2:
            return None
        return f.raw[0]
