"""Telemetry: how each streamed message is built from the vehicle's state, its default rate, and the
interval bookkeeping behind SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM (MAVLink 'Message Interval' service).

Rates run on vehicle time. Messages also written to the .tlog at ``log_rate_hz`` carry the controller and
estimator internals (estimate, setpoint, PID terms, innovation) so one log holds the whole flight.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from autopilot.wire import units
from autopilot.wire.dialect import MAV
from autopilot.wire.instance import HOME_LAT_E7, HOME_LON_E7

if TYPE_CHECKING:  # pragma: no cover
    from .vehicle import Vehicle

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

SENSORS = (
    MAV.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | MAV.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | MAV.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | MAV.MAV_SYS_STATUS_PREARM_CHECK
)


def msg_id(name: str) -> int | None:
    return getattr(MAV, f"MAVLINK_MSG_ID_{name}", None)


class Streams:
    """Per-message intervals. ``due(t)`` lists the names whose time has come on vehicle time ``t``.

    The next send times sit in a heap, so a tick with nothing due costs one comparison and a tick with one
    message due one pop, whatever the number of streams."""

    def __init__(self, defaults: dict[str, float] | None = None) -> None:
        self.defaults = dict(defaults or DEFAULT_RATES_HZ)
        self.rates_hz = dict(self.defaults)
        # Every stream starts at t = 0, so streams of related rates fall on the same ticks and most ticks send
        # nothing. In realtime each tick that runs the framing code pays for it cold (~50 µs after a 10 ms
        # sleep): the default table costs ~0.8 % less CPU at 100 Hz this way than with its streams spread
        # over ten ticks, at the price of a burst of up to 15 messages at whole seconds.
        self._next_s: dict[str, float] = {n: 0.0 for n in self.rates_hz}
        self._heap: list[tuple[float, str]] | None = None  # (next send time, name); rebuilt after a change

    def set_rate(self, name: str, rate_hz: float) -> None:
        self.rates_hz[name] = max(0.0, rate_hz)
        self._next_s[name] = 0.0
        self._heap = None

    def copy(self) -> Streams:
        """The same rates and next send times, as a table of its own."""
        twin = Streams(self.defaults)
        twin.rates_hz = dict(self.rates_hz)
        twin._next_s = dict(self._next_s)
        return twin

    def reset_to_default(self, name: str) -> None:
        self.set_rate(name, self.defaults.get(name, 0.0))

    def interval_us(self, name: str) -> int:
        r = self.rates_hz.get(name, 0.0)
        return int(1e6 / r) if r > 0 else -1

    def due(self, t_s: float) -> list[str]:
        heap = self._heap
        if heap is None:
            heap = self._heap = [(self._next_s[n], n) for n, r in self.rates_hz.items() if r > 0.0]
            heapq.heapify(heap)
        t = t_s + 1e-9
        if not heap or heap[0][0] > t:
            return []
        out, again = [], []
        while heap and heap[0][0] <= t:
            nxt, name = heapq.heappop(heap)
            period = 1.0 / self.rates_hz[name]
            # The next slot on the stream's own grid; after a gap (e.g. a long tick) no burst to catch up.
            nxt = t_s + period if t_s - nxt > period else nxt + period
            self._next_s[name] = nxt
            again.append((nxt, name))  # back in after the loop: each stream at most once per tick
            out.append(name)
        for entry in again:
            heapq.heappush(heap, entry)
        return out


class Builder:
    """Builds each telemetry message from the vehicle.

    ``fields(name)`` gives (message class, encode arguments) without building a pymavlink object, for the
    streams' fast framer (:class:`~autopilot.wire.framing.WireSpec`); ``build(name)`` gives the message object
    (None for unknown names). SIM_STATE is the sim's frame as received (``sim_state_raw``)."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        self._table: dict[str, tuple[type, Callable]] = {
            "HEARTBEAT": (MAV.MAVLink_heartbeat_message, self._heartbeat),
            "SYS_STATUS": (MAV.MAVLink_sys_status_message, self._sys_status),
            "GLOBAL_POSITION_INT": (MAV.MAVLink_global_position_int_message, self._global_position_int),
            "LOCAL_POSITION_NED": (MAV.MAVLink_local_position_ned_message, self._local_position_ned),
            "ALTITUDE": (MAV.MAVLink_altitude_message, self._altitude),
            "ATTITUDE": (MAV.MAVLink_attitude_message, self._attitude),
            "VFR_HUD": (MAV.MAVLink_vfr_hud_message, self._vfr_hud),
            "EXTENDED_SYS_STATE": (MAV.MAVLink_extended_sys_state_message, self._extended_sys_state),
            "HOME_POSITION": (MAV.MAVLink_home_position_message, self._home_position),
            "SYSTEM_TIME": (MAV.MAVLink_system_time_message, self._system_time),
            "SERVO_OUTPUT_RAW": (MAV.MAVLink_servo_output_raw_message, self._servo_output_raw),
            "SCALED_PRESSURE": (MAV.MAVLink_scaled_pressure_message, self._scaled_pressure),
            "PID_TUNING": (MAV.MAVLink_pid_tuning_message, self._pid_tuning),
            "ESTIMATOR_STATUS": (MAV.MAVLink_estimator_status_message, self._estimator_status),
            "POSITION_TARGET_LOCAL_NED": (MAV.MAVLink_position_target_local_ned_message, self._position_target),
            "AUTOPILOT_VERSION": (MAV.MAVLink_autopilot_version_message, self._autopilot_version),
        }

    def fields(self, name: str) -> tuple[type, tuple] | None:
        entry = self._table.get(name)
        return (entry[0], entry[1]()) if entry else None

    def build(self, name: str):
        if name == "SIM_STATE":
            return self.sim_state_raw()
        entry = self._table.get(name)
        return entry[0](*entry[1]()) if entry else None

    def home_position(self):
        return self.build("HOME_POSITION")

    def autopilot_version(self):
        return self.build("AUTOPILOT_VERSION")

    def sim_state_raw(self):
        """The latest SIM_STATE from the sim, as received (None before the first frame)."""
        f = self.v.last_frame
        if f is None or len(f.raw) < 2:
            return None
        return f.raw[0]

    # -- helpers ---------------------------------------------------------------------------------------
    @property
    def _ms(self) -> int:
        return units.s_to_ms_u32(self.v.vehicle_time_s)

    @property
    def _home_amsl_m(self) -> float:
        h = self.v.core.home_amsl_m
        return h if math.isfinite(h) else 0.0

    # -- messages: encode arguments in pymavlink's order ---------------------------------------------------
    def _heartbeat(self) -> tuple:
        core = self.v.core
        base = (
            MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MAV.MAV_MODE_FLAG_GUIDED_ENABLED
            | MAV.MAV_MODE_FLAG_STABILIZE_ENABLED
        )
        if core.armed:
            base |= MAV.MAV_MODE_FLAG_SAFETY_ARMED
        return (MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_GENERIC, base, int(core.mode), self.v.system_status(), 3)

    def _sys_status(self) -> tuple:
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
        return (
            SENSORS,
            SENSORS,
            healthy,
            st.summary_load(),
            16000,
            -1,
            -1,
            0,
            0,
            min(st.missed, 65535),
            min(st.dt_clamps, 65535),
            min(st.overruns, 65535),
            min(v.core.kf.rejected_count, 65535),
            0,
            0,
            0,
        )

    def _global_position_int(self) -> tuple:
        est = self.v.core.estimate
        alt = est.alt_m
        return (
            self._ms,
            HOME_LAT_E7,
            HOME_LON_E7,
            units.m_to_mm(self._home_amsl_m + alt),
            units.m_to_mm(alt),
            0,
            0,
            units.mps_to_cms_i16(units.up_to_ned_z(est.climb_mps)),
            65535,
        )

    def _local_position_ned(self) -> tuple:
        est = self.v.core.estimate
        return (self._ms, 0.0, 0.0, units.up_to_ned_z(est.alt_m), 0.0, 0.0, units.up_to_ned_z(est.climb_mps))

    def _altitude(self) -> tuple:
        v = self.v
        est = v.core.estimate
        baro = v.last_out.baro_alt_m if v.last_out is not None else math.nan
        home = self._home_amsl_m
        # monotonic: raw barometric altitude above home; local and relative: the estimate.
        return (
            units.s_to_us(v.vehicle_time_s),
            baro if math.isfinite(baro) else est.alt_m,
            home + est.alt_m,
            est.alt_m,
            est.alt_m,
            math.nan,
            math.nan,
        )

    def _attitude(self) -> tuple:
        return (self._ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def _vfr_hud(self) -> tuple:
        core = self.v.core
        est = core.estimate
        throttle = int(round(100.0 * min(max(core.u / core.model.u_max, 0.0), 1.0)))
        return (0.0, 0.0, 0, throttle, self._home_amsl_m + est.alt_m, est.climb_mps)

    def _extended_sys_state(self) -> tuple:
        return (MAV.MAV_VTOL_STATE_UNDEFINED, int(self.v.core.state))

    def _home_position(self) -> tuple:
        return (
            HOME_LAT_E7,
            HOME_LON_E7,
            units.m_to_mm(self._home_amsl_m),
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            units.s_to_us(self.v.vehicle_time_s),
        )

    def _system_time(self) -> tuple:
        return (int(time.time() * 1e6), self._ms)

    def _servo_output_raw(self) -> tuple:
        core = self.v.core
        pwm = units.motor_to_pwm(core.u, core.model.u_max)
        return (units.s_to_us(self.v.vehicle_time_s) & 0xFFFFFFFF, 0, pwm, pwm, pwm, pwm) + (0,) * 12

    def _scaled_pressure(self) -> tuple:
        f = self.v.last_frame
        press, temp = (f.press_hpa, f.temp_c) if f is not None else (0.0, 0.0)
        return (self._ms, press, 0.0, int(round(temp * 100)) if math.isfinite(temp) else 0, 0)

    def _pid_tuning(self) -> tuple:
        out = self.v.last_out
        t = out.terms if out is not None else None
        if t is None or not t.valid:
            return (MAV.PID_TUNING_ACCZ, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        # desired: commanded acceleration; achieved: the estimate's climb-rate error (what the D term sees).
        return (MAV.PID_TUNING_ACCZ, t.accel_cmd_mps2, t.err_alt_m, t.ff_mps2, t.p_mps2, t.i_mps2, t.d_mps2, 0.0, 0.0)

    def _estimator_status(self) -> tuple:
        v = self.v
        est = v.core.estimate
        st = v.last_out.est_status if v.last_out is not None else None
        flags = (
            MAV.ESTIMATOR_VELOCITY_VERT | MAV.ESTIMATOR_POS_VERT_ABS | MAV.ESTIMATOR_POS_VERT_AGL if est.valid else 0
        )
        ratio = float(st.test_ratio) if st is not None and math.isfinite(st.test_ratio) else 0.0
        innov = float(st.innovation_m) if st is not None and math.isfinite(st.innovation_m) else 0.0
        # vel_ratio: innovation in metres (our one aiding source); pos_vert_ratio: gate test ratio.
        return (
            units.s_to_us(v.vehicle_time_s),
            flags,
            innov,
            0.0,
            ratio,
            0.0,
            0.0,
            0.0,
            0.0,
            math.sqrt(max(est.var_alt_m2, 0.0)),
        )

    def _position_target(self) -> tuple:
        out = self.v.last_out
        sp = out.setpoint if out is not None else None
        alt, climb, acc = (sp.alt_m, sp.climb_mps, sp.accel_mps2) if sp is not None else (0.0, 0.0, 0.0)
        mask = 0b0000_1001_1011_011  # x, y, vx, vy, afx, afy, yaw, yaw rate ignored
        return (
            self._ms,
            MAV.MAV_FRAME_LOCAL_NED,
            mask,
            0.0,
            0.0,
            units.up_to_ned_z(alt),
            0.0,
            0.0,
            units.up_to_ned_z(climb),
            0.0,
            0.0,
            units.up_to_ned_z(acc),
            0.0,
            0.0,
        )

    def _autopilot_version(self) -> tuple:
        caps = (
            MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        )
        from autopilot import __version__

        major, minor, patch = (int(x) for x in __version__.split(".")[:3])
        sw = (major << 24) | (minor << 16) | (patch << 8) | 0xFF  # FIRMWARE_VERSION_TYPE_OFFICIAL
        uid = 0x5654_4F4C_0000_0000 | self.v.sysid
        return (caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)
