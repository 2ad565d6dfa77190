"""Telemetry: how each message is built from a snapshot of the vehicle, and which ones go out on a tick.

A :class:`Snapshot` is what the messages are made of: the core's outputs (with its status record), the last sensor
frame and the loop statistics, at one vehicle time. :class:`Builder` turns a snapshot into each message's fields;
:class:`Telemetry` sends the streams that are due (each message built and framed once per tick, for every link
due) and writes the controller and estimator internals to the .tlog at the log rate, so one log holds the whole
flight. Rates and their bookkeeping are in :mod:`.streams`.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from typing import Any, NamedTuple

from autopilot.core.mission import MissionState, MissionStatus
from autopilot.core.records import CoreOutputs, Failsafe, FlightState
from autopilot.wire import units
from autopilot.wire.dialect import MAV
from autopilot.wire.instance import HOME_LAT_E7, HOME_LON_E7

from . import telemetry_fusion as fusion
from . import telemetry_imu as imu
from . import telemetry_power as power
from .identity import DEFAULT_IDENTITY, PRODUCT_ID, PX4_FLIGHT_SW_VERSION, VENDOR_ID, Identity
from .identity import capabilities as served_capabilities
from .scheduler import LoopStats
from .simlink import SensorFrame

SENSORS = (
    MAV.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | MAV.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | MAV.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | MAV.MAV_SYS_STATUS_PREARM_CHECK
)


class Snapshot(NamedTuple):
    time_s: float  # vehicle time
    out: CoreOutputs
    frame: SensorFrame | None  # the last sensor frame (None before the first)
    stats: LoopStats


def by_name(cls: Any, **fields: Any) -> tuple:
    """Message ``cls``'s encode arguments in pymavlink's order from every one of its fields by name (a missing or
    misspelt field is a KeyError), for messages with many fields of one type, where an argument's place is easy
    to get wrong."""
    if fields.keys() != set(cls.fieldnames):
        raise KeyError(f"{cls.__name__}: fields {sorted(set(cls.fieldnames) ^ fields.keys())}")
    return tuple(fields[name] for name in cls.fieldnames)


def system_status(out: CoreOutputs, identity: Identity) -> int:
    """HEARTBEAT.system_status: CRITICAL in a failsafe (a fence breach aside, as ArduCopter), BOOT until the
    barometer is zeroed; then, as ArduCopter (DESIGN.md section 5), ACTIVE in the air (TAKEOFF, IN_AIR, LANDING) and
    STANDBY on the ground, armed or not: QGroundControl's "flying" is armed and ACTIVE, CRITICAL or EMERGENCY, and
    it offers Takeoff only when not flying. Generic: ACTIVE whenever armed, as before there was a choice; PX4 the
    same (its commander sends ACTIVE while armed; QGroundControl's PX4 plugin takes "flying" from
    EXTENDED_SYS_STATE's landed_state)."""
    status = out.status
    if status.failsafes & ~Failsafe.FENCE:
        return MAV.MAV_STATE_CRITICAL
    if not status.baro_zeroed:
        return MAV.MAV_STATE_BOOT
    if identity is Identity.ARDUCOPTER:
        in_air = out.armed and out.state != FlightState.ON_GROUND
        return MAV.MAV_STATE_ACTIVE if in_air else MAV.MAV_STATE_STANDBY
    return MAV.MAV_STATE_ACTIVE if out.armed else MAV.MAV_STATE_STANDBY


class Builder:
    """Each telemetry message's encode arguments (pymavlink's order) from a :class:`Snapshot`.

    ``fields(name, snap)`` gives (message class, arguments) without building a pymavlink object, for the fast
    framer (:class:`~autopilot.wire.framing.WireSpec`); ``build(name, snap)`` gives the message object (None for a
    name we do not build). SIM_STATE is the sim's frame as received. ``identity`` sets HEARTBEAT's autopilot and
    system_status rule and AUTOPILOT_VERSION's fields; ``capabilities`` (AUTOPILOT_VERSION's bits, see
    :func:`~.identity.capabilities`) comes from the composition root, which knows the services it built; ``fence``
    says whether the altitude fence is (present, enabled) for SYS_STATUS's geofence bit (the core's
    ``Fence.sys_status``; None: no fence)."""

    def __init__(
        self,
        sysid: int,
        identity: Identity = DEFAULT_IDENTITY,
        capabilities: int | None = None,
        unix_time: Callable[[], float] = time.time,
        fence: Callable[[], tuple[bool, bool]] | None = None,
        imu_monitor: imu.ImuMonitor | None = None,
    ) -> None:
        self.sysid = sysid
        self.fence = fence
        self.imu_monitor = imu_monitor or imu.ImuMonitor()  # every IMU report heard: RAW_IMU, VIBRATION, the log
        imu_state = self.imu_monitor.state
        self.identity = identity
        self.modes = identity.modes  # HEARTBEAT.custom_mode: the identity's number of the core's mode
        self.capabilities = served_capabilities(identity) if capabilities is None else capabilities
        self.unix_time = unix_time  # SYSTEM_TIME carries the host's calendar time
        self._table: dict[str, tuple[Any, Callable[[Snapshot], tuple | None]]] = {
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
            "GPS_RAW_INT": (MAV.MAVLink_gps_raw_int_message, lambda snap: power.gps_raw_int(snap.time_s, snap.out)),
            "BATTERY_STATUS": (MAV.MAVLink_battery_status_message, lambda snap: power.battery_status(snap.out)),
            "MISSION_CURRENT": (MAV.MAVLink_mission_current_message, self._mission_current),
            "EKF_STATUS_REPORT": (MAV.MAVLink_ekf_status_report_message, lambda s: fusion.ekf_status_report(s.out)),
            "DISTANCE_SENSOR": (MAV.MAVLink_distance_sensor_message, lambda s: fusion.distance_sensor(s.time_s, s.out)),
            "RAW_IMU": (MAV.MAVLink_raw_imu_message, lambda s: imu.raw_imu(s.time_s, imu_state())),
            "SCALED_IMU": (MAV.MAVLink_scaled_imu_message, lambda s: imu.scaled_imu(s.time_s, imu_state())),
            "VIBRATION": (MAV.MAVLink_vibration_message, lambda s: imu.vibration(s.time_s, imu_state())),
        }

    def fields(self, name: str, snap: Snapshot) -> tuple[Any, tuple] | None:
        """None for a name we do not build, or one with nothing to say now (DISTANCE_SENSOR without a sensor)."""
        entry = self._table.get(name)
        args = entry[1](snap) if entry else None
        return (entry[0], args) if entry and args is not None else None

    def build(self, name: str, snap: Snapshot) -> Any:
        if name == "SIM_STATE":
            return sim_state_raw(snap)
        entry = self.fields(name, snap)
        return entry[0](*entry[1]) if entry else None

    # -- messages: encode arguments in pymavlink's order ---------------------------------------------------
    def _heartbeat(self, snap: Snapshot) -> tuple:
        out = snap.out
        base = (
            MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MAV.MAV_MODE_FLAG_GUIDED_ENABLED
            | MAV.MAV_MODE_FLAG_STABILIZE_ENABLED
        )
        if out.armed:
            base |= MAV.MAV_MODE_FLAG_SAFETY_ARMED
        identity = self.identity
        mode = self.modes.number_of(out.mode)
        return (MAV.MAV_TYPE_QUADROTOR, identity.mav_autopilot, base, mode, system_status(out, identity), 3)

    def _sys_status(self, snap: Snapshot) -> tuple:
        out, st = snap.out, snap.stats
        status = out.status
        healthy = SENSORS
        if not out.baro_fresh or status.failsafes & Failsafe.BARO:
            healthy &= ~MAV.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        if status.failsafes & ~(Failsafe.BATTERY | Failsafe.FENCE):  # those have their own bits
            healthy &= ~MAV.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        if status.prearm_failures:
            healthy &= ~MAV.MAV_SYS_STATUS_PREARM_CHECK
        extra_present, extra_healthy = power.sensor_bits(out)  # GPS and battery
        imu_present, imu_healthy = imu.sensor_bits(status.imu)
        extra_present, extra_healthy = extra_present | imu_present, extra_healthy | imu_healthy
        fence_present, fence_enabled = self.fence() if self.fence is not None else (False, False)
        # The geofence bit as AC_Fence's sys_status_*: healthy unless breached, so also with no fence (MAVProxy says
        # "fence breach" when the bit is clear).
        if not status.failsafes & Failsafe.FENCE:
            extra_healthy |= MAV.MAV_SYS_STATUS_GEOFENCE
        voltage_mv, current_ca, remaining_pct = power.sys_status_battery(out)
        return by_name(
            MAV.MAVLink_sys_status_message,
            onboard_control_sensors_present=SENSORS | extra_present | (MAV.MAV_SYS_STATUS_GEOFENCE * fence_present),
            onboard_control_sensors_enabled=SENSORS | extra_present | (MAV.MAV_SYS_STATUS_GEOFENCE * fence_enabled),
            onboard_control_sensors_health=healthy | extra_healthy,
            load=st.load_permille(),
            voltage_battery=voltage_mv,
            current_battery=current_ca,
            battery_remaining=remaining_pct,
            drop_rate_comm=0,
            errors_comm=0,
            # The spare counters: the loop's missed ticks, dt clamps and task overruns, the estimator's rejections.
            errors_count1=min(st.missed, 65535),
            errors_count2=min(st.dt_clamps, 65535),
            errors_count3=min(st.overruns, 65535),
            errors_count4=min(status.est_rejected, 65535),
            onboard_control_sensors_present_extended=0,
            onboard_control_sensors_enabled_extended=0,
            onboard_control_sensors_health_extended=0,
        )

    @staticmethod
    def _global_position_int(snap: Snapshot) -> tuple:
        est = snap.out.estimate
        alt = est.alt_m
        return (
            units.s_to_ms_u32(snap.time_s),
            HOME_LAT_E7,
            HOME_LON_E7,
            units.m_to_mm(_home_amsl_m(snap) + alt),
            units.m_to_mm(alt),
            0,
            0,
            units.mps_to_cms_i16(units.up_to_ned_z(est.climb_mps)),
            65535,
        )

    @staticmethod
    def _local_position_ned(snap: Snapshot) -> tuple:
        est = snap.out.estimate
        return (
            units.s_to_ms_u32(snap.time_s),
            0.0,
            0.0,
            units.up_to_ned_z(est.alt_m),
            0.0,
            0.0,
            units.up_to_ned_z(est.climb_mps),
        )

    @staticmethod
    def _altitude(snap: Snapshot) -> tuple:
        out = snap.out
        est = out.estimate
        baro = out.baro_alt_m
        home = _home_amsl_m(snap)
        # monotonic: raw barometric altitude above home; local and relative: the estimate.
        return (
            units.s_to_us(snap.time_s),
            baro if math.isfinite(baro) else est.alt_m,
            home + est.alt_m,
            est.alt_m,
            est.alt_m,
            math.nan,
            math.nan,
        )

    @staticmethod
    def _attitude(snap: Snapshot) -> tuple:
        return (units.s_to_ms_u32(snap.time_s), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    @staticmethod
    def _vfr_hud(snap: Snapshot) -> tuple:
        out = snap.out
        est = out.estimate
        throttle = int(round(100.0 * min(max(out.u / out.status.u_max, 0.0), 1.0)))
        return (0.0, 0.0, 0, throttle, _home_amsl_m(snap) + est.alt_m, est.climb_mps)

    @staticmethod
    def _extended_sys_state(snap: Snapshot) -> tuple:
        # vtol_state UNDEFINED: what ArduCopter and PX4 send for a multirotor (PX4: MC only when it is a VTOL);
        # landed_state the land detector's, as both send it (PX4: TAKEOFF in its Takeoff mode, LANDING landing).
        return (MAV.MAV_VTOL_STATE_UNDEFINED, int(snap.out.state))

    @staticmethod
    def _home_position(snap: Snapshot) -> tuple:
        return (
            HOME_LAT_E7,
            HOME_LON_E7,
            units.m_to_mm(_home_amsl_m(snap)),
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            units.s_to_us(snap.time_s),
        )

    def _system_time(self, snap: Snapshot) -> tuple:
        return (int(self.unix_time() * 1e6), units.s_to_ms_u32(snap.time_s))

    @staticmethod
    def _servo_output_raw(snap: Snapshot) -> tuple:
        out = snap.out
        pwm = units.motor_to_pwm(out.u, out.status.u_max)
        return (units.s_to_us(snap.time_s) & 0xFFFFFFFF, 0, pwm, pwm, pwm, pwm) + (0,) * 12

    @staticmethod
    def _scaled_pressure(snap: Snapshot) -> tuple:
        f = snap.frame
        press, temp = (f.press_hpa, f.temp_c) if f is not None else (0.0, 0.0)
        return (units.s_to_ms_u32(snap.time_s), press, 0.0, int(round(temp * 100)) if math.isfinite(temp) else 0, 0)

    @staticmethod
    def _pid_tuning(snap: Snapshot) -> tuple:
        t = snap.out.terms
        if t is None or not t.valid:
            return (MAV.PID_TUNING_ACCZ, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        # desired: commanded acceleration; achieved: the estimate's climb-rate error (what the D term sees).
        return (MAV.PID_TUNING_ACCZ, t.accel_cmd_mps2, t.err_alt_m, t.ff_mps2, t.p_mps2, t.i_mps2, t.d_mps2, 0.0, 0.0)

    @staticmethod
    def _estimator_status(snap: Snapshot) -> tuple:
        fused = fusion.estimator_status(snap.time_s, snap.out)
        if fused is not None:
            return fused
        est = snap.out.estimate
        st = snap.out.est_status
        vert = MAV.ESTIMATOR_VELOCITY_VERT | MAV.ESTIMATOR_POS_VERT_ABS | MAV.ESTIMATOR_POS_VERT_AGL if est.valid else 0
        flags = vert | fusion.horizontal_flags(snap.out) | imu.estimator_flags(snap.out.status.imu)[1]
        ratio = float(st.test_ratio) if st is not None and math.isfinite(st.test_ratio) else 0.0
        innov = float(st.innovation_m) if st is not None and math.isfinite(st.innovation_m) else 0.0
        # vel_ratio: innovation in metres (our one aiding source); pos_vert_ratio: gate test ratio.
        return (
            units.s_to_us(snap.time_s),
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

    @staticmethod
    def _position_target(snap: Snapshot) -> tuple:
        sp = snap.out.setpoint
        alt, climb, acc = sp.alt_m, sp.climb_mps, sp.accel_mps2
        mask = 0b0000_1001_1011_011  # x, y, vx, vy, afx, afy, yaw, yaw rate ignored
        return (
            units.s_to_ms_u32(snap.time_s),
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

    def _mission_current(self, snap: Snapshot) -> tuple:
        return _mission_current(snap, 1 if self.identity is Identity.PX4 else 0)

    def _autopilot_version(self, snap: Snapshot) -> tuple:
        from autopilot import __version__

        identity = self.identity
        major, minor, patch = (int(x) for x in __version__.split(".")[:3])
        # flight_sw_version: major, minor, patch, FIRMWARE_VERSION_TYPE from the high byte down (common.xml).
        sw = (major << 24) | (minor << 16) | (patch << 8) | identity.firmware_type
        middleware = 0
        if identity is Identity.PX4:  # PX4's version in its layout; its middleware_sw_version repeats it
            sw = middleware = PX4_FLIGHT_SW_VERSION
        uid = 0x5654_4F4C_0000_0000 | self.sysid
        vendor, product = (VENDOR_ID, PRODUCT_ID) if identity is Identity.ARDUCOPTER else (0, 0)
        return (self.capabilities, sw, middleware, 0, 0, [0] * 8, [0] * 8, [0] * 8, vendor, product, uid, [0] * 18)


_NO_MISSION = MissionStatus(0, 0, MissionState.NO_MISSION, 0, 0)
_PLAN_IDS = struct.Struct("<III")  # MISSION_CURRENT's mission_id, fence_id, rally_points_id (common.xml extensions)


def _mission_current(snap: Snapshot, off: int = 0) -> tuple:
    """MISSION_CURRENT; ``off`` 1 under PX4, whose plans have no home item (their seq 0 is the core's item 1)."""
    st = snap.out.mission or _NO_MISSION
    return (st.seq - off if st.seq else 0, st.total, int(st.state), st.mode)


def _mission_ids(snap: Snapshot) -> bytes:
    """The plan ids the dialect lacks: the mission's opaque id (the one MISSION_COUNT and MISSION_ACK carry); no
    fence or rally plan."""
    return _PLAN_IDS.pack((snap.out.mission or _NO_MISSION).opaque_id, 0, 0)


# Extension fields newer than pymavlink's dialect, by message: bytes the downlink appends to the payload
# (framing.extended_frame).
EXTENSIONS: dict[str, Callable[[Snapshot], bytes]] = {"MISSION_CURRENT": _mission_ids}


def _home_amsl_m(snap: Snapshot) -> float:
    h = snap.out.status.home_amsl_m
    return h if math.isfinite(h) else 0.0


def sim_state_raw(snap: Snapshot) -> Any:
    """The latest SIM_STATE from the sim, as received (None before the first frame)."""
    f = snap.frame
    if f is None or len(f.raw) < 2:
        return None
    raw = f.raw[0]
    return raw if raw.get_type() == "SIM_STATE" else None  # a frame without truth may start with a GPS report
