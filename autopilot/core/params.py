"""The parameter table: one declaration per parameter (name ≤ 16 chars, default, unit, range, doc).

Like PX4's ``*_params.yaml`` and ArduPilot's ``@Param`` blocks, this table is the single source: the MAVLink
parameter protocol serves it (all REAL32 on the wire), the core is configured from it, and the docs'
parameter reference (docs/reference/parameters.md) is generated from it
(``python -m autopilot.core.params --markdown``).
Units are SI (m, m/s, s) with one exception: a parameter whose name ArduCopter also uses has ArduCopter's meaning
and unit (LAND_SPEED cm/s, RTL_ALT cm, RTL_LOIT_TIME ms, MOT_SPIN_ARM, FS_GCS_ENABLE's values...), because a
ground station shows ArduCopter's description for it. Each row says its unit.
"""

from __future__ import annotations

import math
import struct
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from .errors import ConfigError


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    unit: str
    min: float
    max: float
    doc: str
    integer: bool = False
    reboot: bool = False  # takes effect at the next start only

    def __post_init__(self) -> None:
        if not (1 <= len(self.name) <= 16) or not self.name.isascii():
            raise ConfigError(f"parameter name {self.name!r} must be 1..16 ASCII characters")
        if not (self.min <= self.default <= self.max):
            raise ConfigError(f"parameter {self.name}: default {self.default} outside [{self.min}, {self.max}]")


def _p(*args, **kw) -> ParamSpec:
    return ParamSpec(*args, **kw)


# Gains: chosen to reproduce the paper's Fig. 13-14 (docs/paper.md, "Controller gains").
# Ranges: what flies. Each range is the interval around the default where the demo's flight (10 m, a hold with a
# 1 N gust up or down, land; shaped and raw reference) meets the demo's criteria, found by
# `python -m sim_bridge.sweep.ranges_study` and rounded inwards (docs/sweeps.md, "Every range flies").
# KF_R too: the paper's R = 1e-6 ... 1e4 experiments (vtol-paper) build their filters directly, not through this
# table; and LAND_SPEED, below ArduCopter's 200 cm/s, as faster landings touch down over the demo's 1 m/s.
PARAMS: tuple[ParamSpec, ...] = (
    _p("ALT_KP", 0.5, "1/s^2", 0.33, 1.1, "Altitude error gain Kp of eq. 10 (acceleration per metre of error)"),
    _p("ALT_KI", 0.1, "1/s^3", 0.0, 0.6, "Integral gain Ki of eq. 10"),
    _p("ALT_KD", 1.3, "1/s", 1.1, 2.4, "Climb-rate error gain Kd of eq. 10 (derivative on the estimate)"),
    _p("ALT_IMAX", 0.25, "m.s", 0.0, 1.0, "Integral clamp of eq. 15: xi in [-ALT_IMAX, ALT_IMAX]"),
    # Beyond the paper: the disturbance observer (autopilot/core/disturbance.py) cancels what the model does not
    # explain (wind); ALT_DOB_EN 0 is the paper's loop exactly. Below 1 rad/s it fights the PID (a slow mode: the
    # demo's hold misses at 0.5), above 6 it passes the barometer's noise (the hold misses at 7, the overshoot at 8).
    # With it on, ALT_KI above 0.6 is a second integrator too many (the hold misses at 0.7).
    _p("ALT_DOB_EN", 1, "", 0, 1, "1: cancel the disturbance observer's estimate; 0: the paper's loop", integer=True),
    _p("ALT_DOB_W", 3.0, "rad/s", 1.0, 6.0, "Disturbance observer bandwidth: the radius of its three poles"),
    _p("ALT_DOB_MAX", 2.0, "m/s^2", 0.0, 5.0, "Largest disturbance the observer may cancel"),
    _p(
        "ALT_REF_ENABLE",
        1,
        "",
        0,
        1,
        "1: shaped reference (climb and acceleration limits, feed-forward); 0: raw step as in the paper",
        integer=True,
    ),
    _p("ALT_CLIMB_MAX", 2.5, "m/s", 0.5, 10.0, "Largest climb rate of the shaped reference"),
    _p("ALT_SINK_MAX", 1.5, "m/s", 0.1, 10.0, "Largest sink rate of the shaped reference"),
    _p("ALT_ACC_MAX", 2.5, "m/s^2", 0.32, 11.0, "Largest acceleration of the shaped reference"),
    _p("ALT_MAX", 120.0, "m", 1.0, 10000.0, "Highest altitude target accepted above home"),
    _p("TKOFF_ALT", 10.0, "m", 0.5, 1000.0, "Takeoff altitude when NAV_TAKEOFF gives 0 or NaN"),
    _p(
        "TKOFF_TIMEOUT", 30.0, "s", 1.0, 600.0, "Takeoff must leave the ground within this much vehicle time, else land"
    ),
    _p(
        "LAND_SPEED",
        50,
        "cm/s",
        30,
        95,
        "Descent rate in LAND and RTL (ArduCopter's; 95 at most: a touchdown under 1 m/s)",
        integer=True,
    ),
    _p("WP_ALT_ACC", 0.3, "m", 0.05, 5.0, "Mission: an item's altitude is reached when the estimate is this close"),
    _p(
        "RTL_ALT",
        1500,
        "cm",
        0,
        300000,
        "RTL climbs to this height above home if lower (ArduCopter's); 0: return at the current altitude",
        integer=True,
    ),
    _p("RTL_LOIT_TIME", 5000, "ms", 0, 60000, "RTL waits this long over home before landing", integer=True),
    _p(
        "DISARM_DELAY",
        10.0,
        "s",
        0.0,
        127.0,
        "Auto-disarm this long after landing or arming without takeoff (0 = never)",
    ),
    _p(
        "MOT_SPIN_ARM",
        0.1,
        "",
        0.0,
        0.2,
        "Motor command armed on the ground, fraction of the output range (ArduCopter's)",
    ),
    _p("KF_Q_ALT", 0.1, "m^2/s", 1e-9, 0.3, "Kalman process noise intensity on altitude (paper Q = 0.1 I)"),
    _p("KF_Q_CLIMB", 0.1, "m^2/s^3", 0.05, 100.0, "Kalman process noise intensity on climb rate"),
    _p("KF_R", 0.01, "m^2.s", 1e-4, 0.03, "Kalman measurement noise intensity (paper R = 0.01); variance R/dt"),
    _p("KF_GATE", 25.0, "", 1.0, 1e6, "Innovation gate on normalised innovation squared (25 = 5 sigma)"),
    # Altitude sources beyond the barometer (autopilot/core/fusion.py; PX4's EKF2_GPS_CTRL / EKF2_RNG_CTRL idea).
    _p("ALT_SRC_GPS", 0, "", 0, 1, "1: fuse GPS altitude (three-state filter with a baro bias); 0: off", integer=True),
    _p("ALT_SRC_RNG", 0, "", 0, 1, "1: fuse the downward rangefinder inside its range; 0: off", integer=True),
    _p("ALT_GPS_NOISE", 1.5, "m", 0.01, 100.0, "GPS altitude noise, one sigma"),
    _p("ALT_GPS_DELAY", 0, "ms", 0, 1000, "GPS latency: fixes are fused against the state this long ago", integer=True),
    _p("ALT_GPS_GATE", 25.0, "", 1.0, 1e6, "GPS altitude innovation gate, normalised innovation squared"),
    _p("ALT_RNG_NOISE", 0.02, "m", 0.001, 10.0, "Rangefinder distance noise, one sigma"),
    _p("ALT_RNG_GNDCLR", 0.1, "m", 0.0, 2.0, "Rangefinder distance when landed (ArduPilot's RNGFND1_GNDCLEAR)"),
    _p("ALT_RNG_GATE", 25.0, "", 1.0, 1e6, "Rangefinder innovation gate, normalised innovation squared"),
    _p("KF_Q_BIAS", 1e-3, "m^2/s", 1e-9, 1e3, "Process noise intensity of the baro bias state (random walk)"),
    _p("VEH_MASS", 2.5, "kg", 0.5, 100.0, "Vehicle mass m used by the feed-forward and the filter"),
    _p("VEH_KU", 30.0, "N", 0.1, 1000.0, "Thrust coefficient k_u (T = k_u u^2)"),
    _p("VEH_DRAG", 0.5, "N.s/m", 0.0, 3.0, "Linear drag coefficient B"),
    _p("THR_MAX_G", 3.0, "", 1.1, 10.0, "Thrust limit T_max as a multiple of m g (paper eq. 14)"),
    _p("BARO_TIMEOUT", 0.5, "s", 0.05, 10.0, "A barometer older than this (vehicle time) is stale"),
    _p(
        "FS_GCS_ENABLE",
        0,
        "",
        0,
        7,
        "GCS heartbeat loss (ArduCopter's values): 0 off, 1 RTL, 5 land, 7 brake; 2, 3, 6 RTL, 4 land",
        integer=True,
    ),
    _p("FS_GCS_TIMEOUT", 5.0, "s", 1.0, 120.0, "GCS heartbeat loss after this much wall time"),
    # Battery and GPS (ArduPilot's names, units and meanings: AP_BattMonitor, ArduCopter's failsafe).
    _p("BATT_CAPACITY", 5000.0, "mAh", 1.0, 1e6, "Pack capacity: remaining = capacity - consumed (ArduPilot unit)"),
    _p("BATT_LOW_MAH", 0.0, "mAh", 0.0, 1e6, "Battery low below this remaining capacity (0 = off)"),
    _p("BATT_LOW_VOLT", 0.0, "V", 0.0, 100.0, "Battery low below this voltage for BATT_LOW_TIMER (0 = off)"),
    _p("BATT_LOW_TIMER", 10.0, "s", 0.0, 120.0, "How long the voltage must stay below BATT_LOW_VOLT"),
    _p(
        "BATT_FS_LOW_ACT",
        0,
        "",
        0,
        2,
        "Battery low: 0 report only, 1 land, 2 RTL (lands until RTL exists)",
        integer=True,
    ),
    _p("ARMING_GPS", 0, "", 0, 1, "1: arming needs a GPS 3D fix", integer=True),
    _p(
        "SIM_FAIL_EN",
        0,
        "",
        0,
        1,
        "1: MAV_CMD_INJECT_FAILURE accepted (PX4's SYS_FAILURE_EN); 0: refused",
        integer=True,
    ),
    # Pilot input (autopilot/core/pilot.py; autopilot/shell/sticks.py): ArduCopter's names, units, defaults and
    # meanings. THR_DZ is in ArduCopter's PWM microseconds around mid stick, on the 0 ... 1000 throttle scale.
    _p("THR_DZ", 100, "PWM", 0, 300, "Throttle dead zone around mid stick in ALT_HOLD and LOITER", integer=True),
    _p("PILOT_SPEED_UP", 250, "cm/s", 50, 500, "Climb rate at full stick in ALT_HOLD and LOITER", integer=True),
    _p("PILOT_SPEED_DN", 0, "cm/s", 0, 500, "Descent rate at zero throttle stick; 0: PILOT_SPEED_UP", integer=True),
    _p("PILOT_ACCEL_Z", 250, "cm/s/s", 50, 500, "Vertical acceleration of the stick's climb rate", integer=True),
    _p("RC_OVERRIDE_TIME", 3.0, "s", -1.0, 120.0, "Stick stream lost after this wall time; -1 never, 0 sticks off"),
    _p(
        "FS_THR_ENABLE",
        1,
        "",
        0,
        7,
        "Stick lost in ALT_HOLD, LOITER, BRAKE (ArduCopter's values): 0 off, 1 RTL, 3 land, 7 brake; 2 4 6 RTL, 5 land",
        integer=True,
    ),
    _p("SYSID_MYGCS", 255, "", 1, 255, "The ground station in control: sticks only from this system id", integer=True),
    # The altitude fence (autopilot/core/fence.py): ArduCopter's AC_Fence parameters, meanings, defaults and units.
    _p("FENCE_ENABLE", 0, "", 0, 1, "1: the fences of FENCE_TYPE are on (ArduCopter's); 0: off", integer=True),
    _p(
        "FENCE_TYPE",
        7,
        "",
        0,
        15,
        "Fences, a bitmask: 1 max altitude, 2 circle, 4 polygon, 8 min altitude (only 1 and 8 can be breached here)",
        integer=True,
    ),
    _p("FENCE_ALT_MAX", 100.0, "m", 10.0, 1000.0, "Fence ceiling above home: at or above it the fence is breached"),
    _p("FENCE_ALT_MIN", -10.0, "m", -100.0, 100.0, "Fence floor above home, on once FENCE_MARGIN above it"),
    _p("FENCE_MARGIN", 2.0, "m", 1.0, 10.0, "Distance kept from the fence: RTL returns this far under the ceiling"),
    _p(
        "FENCE_ACTION",
        1,
        "",
        0,
        5,
        "Breach action (ArduCopter's): 0 report only, 1 RTL or land, 2 land, 3 RTL or land, 4 brake or land, 5 land",
        integer=True,
    ),
    # Onboard logs and the .tlog on disk (autopilot/shell/onboard_log.py, tlog.py; docs/logs.md). LOG_MAX_FILES is
    # ArduPilot's; LOG_MAX_MB is this project's cap in place of ArduPilot's free-space rule (LOG_FILE_MB_FREE).
    _p("LOG_MAX_MB", 500.0, "MB", 1.0, 100000.0, "Cap on the .bin logs, and on the .tlogs: oldest deleted first"),
    _p(
        "LOG_MAX_FILES",
        500,
        "",
        2,
        500,
        "At most this many .bin logs kept (ArduPilot's): oldest deleted first",
        integer=True,
    ),
    # The filter predicting from the accelerometer (autopilot/core/imu_filter.py, docs/imu.md): EKF3's noise
    # parameters EK3_ACC_P_NSE and EK3_ABIAS_P_NSE, their defaults and units.
    _p(
        "ALT_PRED_SRC",
        1,
        "",
        0,
        1,
        "Filter prediction: 1 the accelerometer while it is healthy (else the model); 0 the paper's thrust model",
        integer=True,
    ),
    _p("KF_ACC_NSE", 0.35, "m/s^2", 0.01, 1.0, "Accelerometer noise of the IMU filter (EKF3's EK3_ACC_P_NSE)"),
    _p("KF_ABIAS_NSE", 0.02, "m/s^3", 1e-5, 0.05, "Accelerometer bias random walk (EKF3's EK3_ABIAS_P_NSE)"),
    # Measured, the disturbance needs no guard against the observer's beliefs: the limit covers a 2-3 kg vehicle with
    # k_u off by 10 % (3.3 m/s^2) and a 3 N gust on it (1.5 m/s^2).
    _p("ALT_DMEAS_MAX", 5.0, "m/s^2", 0.0, 8.0, "Largest measured disturbance (predicting from the IMU) cancelled"),
    # The hover throttle learnt in flight (autopilot/core/hover.py): ArduCopter's names, values and range. Here the
    # hover throttle is the hover command as a fraction of the output range, u_hover / u_max, u_max = sqrt(T_max/k_u);
    # the model's is 1/sqrt(THR_MAX_G) (VEH_MASS and VEH_KU cancel: 0.5774 with the defaults), which 0 stands for.
    _p(
        "MOT_HOVER_LEARN",
        2,
        "",
        0,
        2,
        "Hover throttle learnt in flight (ArduCopter's): 0 off, 1 learn, 2 learn and save MOT_THST_HOVER at disarm",
        integer=True,
    ),
    _p(
        "MOT_THST_HOVER",
        0.0,
        "",
        0.0,
        0.6875,
        "Hover command as a fraction of the output range, learnt or set; 0: the model's (1/sqrt(THR_MAX_G)); >= 0.125",
    ),
    # PX4's Offboard mode (autopilot/core/modes_px4.py; the stream's loss timed by autopilot/shell/offboard.py on wall
    # time): ArduCopter has no such mode, so the names are PX4's concept (COM_OF_LOSS_T, COM_OBL_RC_ACT) shortened.
    _p("OFB_LOSS_T", 1.0, "s", 0.1, 60.0, "Offboard: the setpoint stream is lost after this much wall time"),
    _p(
        "OFB_LOSS_ACT",
        0,
        "",
        0,
        5,
        "Offboard stream lost (PX4's COM_OBL_RC_ACT): 0 Position, 1 Altitude, 2 Altitude, 3 Return, 4 Land, 5 Hold",
        integer=True,
    ),
)

PARAM_INDEX: dict[str, int] = {spec.name: i for i, spec in enumerate(PARAMS)}
SPECS: dict[str, ParamSpec] = {spec.name: spec for spec in PARAMS}


REAL32_MIN_NORMAL = 1.1754943508222875e-38  # FLT_MIN: the smallest normal IEEE single


def as_real32(value: float) -> float:
    """The value as the wire carries it (IEEE single precision)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


class ParamSet:
    """Current values, validated against the table. ``set`` never raises on bad input: it refuses."""

    def __init__(self, values: Mapping[str, float] | None = None) -> None:
        self._values = {s.name: float(s.default) for s in PARAMS}
        self.version = 0  # bumped on every accepted change, so consumers re-read cheaply
        self._to_save: dict[str, None] = {}  # names save() set, in order, for the shell to persist
        if values:
            for name, value in values.items():
                ok, reason = self.set(name, value)
                if not ok:
                    raise ConfigError(reason)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get(self, name: str, default: float | None = None) -> float | None:
        return self._values.get(name.upper(), default)

    def items(self) -> Iterable[tuple[str, float]]:
        return ((s.name, self._values[s.name]) for s in PARAMS)

    def as_dict(self) -> dict[str, float]:
        return dict(self.items())

    def check(self, name: str, value: float | str) -> tuple[bool, str, float]:
        """(ok, reason, value as stored) for a proposed value (a number, or the text of one, as ``--param``
        gives it), without applying it."""
        spec = SPECS.get(name)
        if spec is None:
            return False, f"unknown parameter {name!r}", math.nan
        try:
            value = float(value)
        except (TypeError, ValueError):
            return False, f"{name}: value {value!r} is not a number", self._values[name]
        if not math.isfinite(value):
            return False, f"{name}: value must be finite", self._values[name]
        if value != 0.0 and abs(value) < REAL32_MIN_NORMAL:
            # PARAM_SET carries a REAL32 (MAVLink parameter protocol); a subnormal one (IEEE 754 binary32, below
            # FLT_MIN) is 0 in effect but not in name (DISARM_DELAY 1.4e-45 s): refused, so a setting is meant.
            return False, f"{name}: {value:g} is a subnormal REAL32: use 0 or a normal number", self._values[name]
        if spec.integer:
            value = float(round(value))
        if not (spec.min <= value <= spec.max):
            return (
                False,
                f"{name}: {value:g} outside [{spec.min:g}, {spec.max:g}] {spec.unit}".rstrip(),
                self._values[name],
            )
        return True, "", as_real32(value)

    def set(self, name: str, value: float | str) -> tuple[bool, str]:
        ok, reason, stored = self.check(name, value)
        if ok and stored != self._values[name]:
            self._values[name] = stored
            self.version += 1
        return ok, reason

    def save(self, name: str, value: float) -> tuple[bool, str]:
        """Set ``name`` and ask for it to be persisted: a value the vehicle changes itself (ArduPilot's
        ``AP_Param::set_and_save``, as the learnt MOT_THST_HOVER at disarm). The shell takes the names with
        :meth:`drain_saved` and persists and announces them as it does a PARAM_SET."""
        ok, reason = self.set(name, value)
        if ok:
            self._to_save[name] = None
        return ok, reason

    def drain_saved(self) -> list[str]:
        """The names :meth:`save` changed since the last call, once each."""
        names = list(self._to_save)
        self._to_save.clear()
        return names


def markdown_table() -> str:
    """The parameter reference's table (docs/reference/parameters.md), generated from :data:`PARAMS`."""
    rows = ["| name | default | unit | range | description |", "|---|---|---|---|---|"]
    for s in PARAMS:
        rows.append(f"| `{s.name}` | {s.default:g} | {s.unit} | {s.min:g} … {s.max:g} | {s.doc} |")
    return "\n".join(rows)


if __name__ == "__main__":  # pragma: no cover - a docs helper
    if "--markdown" in sys.argv:
        print(markdown_table())
