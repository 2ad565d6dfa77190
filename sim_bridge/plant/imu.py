"""IMU model: accelerometer, gyro and magnetometer of a level, non-rotating airframe pointing north, at the tick rate.

The airframe only moves vertically, so the body frame (FRD, MAVLink's) is the local NED frame: the accelerometer
measures the specific force f = a − g, which for a vertical acceleration z̈ (up) reads zacc = −(z̈ + g) and 0 on x
and y; the gyro reads no rotation; the magnetometer reads the earth's field. On these the sensor's errors, the kinds
ArduPilot's SITL simulates (libraries/SITL/SIM_*, AP_InertialSensor_SITL):

- white noise per sample (``accel_noise_mps2``, ``gyro_noise_rps``, ``mag_noise_gauss``; SIM_ACC1_RND's floor);
- a constant bias (``accel_bias_mps2`` on each axis, ``gyro_bias_rps``; SIM_ACC1_BIAS, SIM_GYR1_BIAS);
- the accelerometer's bias drift, a random walk of ``accel_drift_mps2_rts`` m/s² per √s on each axis (the temperature
  drift SITL models with SIM_IMUT_*);
- a scale-factor error ``accel_scale`` (measured = (1 + scale) · true; SIM_ACC1_SCAL);
- motor vibration, a sinusoid of ``vib_mps2`` amplitude at ``vib_freq_hz`` on each axis (a third of a turn apart)
  whose frequency jitters by ``VIB_FREQ_JITTER`` from sample to sample, as SITL smears its motor peaks (SIM_VIB_FREQ,
  scaled by SIM_ACC1_RND); only while the motors turn (``motors_on``), as in SITL;
- clipping at ``clip_mps2`` per axis (16 g: a common MEMS full-scale range; ArduPilot counts clipping at 15.5 g).

SITL's SIM_ACC_TRIM (a board mounted off level) is not modelled: a level airframe reads gravity on z only here.

Randomness: each kind of error draws from a generator of its own, seeded with (IMU_STREAM, sub-stream, seed), and is
drawn only when it is on, so turning one on changes no other's draws; the IMU as a whole is a stream of its own, so
the barometer, GPS and rangefinder read the same with it or without it. The draws are made a block of ticks at a
time (plain Python floats per tick after that), so a read costs a call and a few additions. A block is one flat list,
not a list per tick: a thousand new lists at once would set off the garbage collector in the middle of a tick.

Failures (MAV_CMD_INJECT_FAILURE, units FAILURE_UNIT_SENSOR_ACCEL, _GYRO, _MAG) go through the generic
:class:`~.injection.SensorFailure` per sensor; a sensor that does not publish has its ``fields_updated`` bits clear
and NaN values (the table of what each type does is in :mod:`.injection`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np

from autopilot.core.model import GRAVITY_MPS2
from autopilot.core.records import IMU_ACCEL_BITS, IMU_GYRO_BITS, IMU_MAG_BITS

from .injection import OK, SensorFailure
from .streams import IMU_STREAM

# The earth's field at home (47.3977 N, 8.5456 E, sea level; WMM2025 for 2026.0, rounded): total 48.1 µT,
# inclination 63.7° down, declination 3.2° east. A level airframe pointing (true) north reads it in NED = FRD, gauss.
EARTH_FIELD_GAUSS = (0.2128, 0.0119, 0.4313)
G_MPS2 = 9.80665  # standard gravity, for the clipping range in g only (the plant's g is GRAVITY_MPS2)
BLOCK_TICKS = 1024  # ticks of noise drawn at once
VIB_FREQ_JITTER = 0.12  # the vibration's frequency varies by this fraction (1 sigma) per sample, as SITL's
GARBAGE_GYRO_RPS = math.radians(2000.0)  # a common gyro full-scale range
GARBAGE_MAG_GAUSS = 4.0
WRONG_ACCEL_MPS2 = 3.0  # WRONG: the accelerometer reads this much more specific force up (z less negative)
WRONG_GYRO_RPS = 0.2  # WRONG: a rotation on every axis that is not happening
SUB_ACCEL_NOISE, SUB_ACCEL_DRIFT, SUB_VIBRATION, SUB_GYRO_NOISE, SUB_MAG_NOISE, SUB_GARBAGE = range(6)
ALL_FIELDS = IMU_ACCEL_BITS | IMU_GYRO_BITS | IMU_MAG_BITS
_NAN3 = (math.nan, math.nan, math.nan)
_INDEX = {0: 1, 1: 0, 2: 2}  # FAILURE_UNIT_SENSOR_GYRO, _ACCEL, _MAG to HIL_SENSOR's order (accel, gyro, mag)


@dataclass(frozen=True)
class ImuConfig:
    """The IMU's errors (units in the names; see the module docstring for each). The defaults are a small, realistic
    noise and no other error."""

    accel_noise_mps2: float = field(default=0.02, metadata={"help": "accelerometer noise sigma per sample, m/s^2"})
    accel_bias_mps2: float = field(default=0.0, metadata={"help": "accelerometer bias on each axis, m/s^2"})
    accel_drift_mps2_rts: float = field(
        default=0.0, metadata={"help": "accelerometer bias random walk on each axis, m/s^2 per root second"}
    )
    accel_scale: float = field(default=0.0, metadata={"help": "accelerometer scale-factor error, fraction"})
    vib_mps2: float = field(default=0.0, metadata={"help": "motor vibration amplitude on each axis, m/s^2"})
    vib_freq_hz: float = field(default=0.0, metadata={"help": "motor vibration frequency, Hz"})
    clip_mps2: float = field(default=16.0 * G_MPS2, metadata={"help": "accelerometer range (clipping), m/s^2"})
    gyro_noise_rps: float = field(default=0.001, metadata={"help": "gyro noise sigma per sample, rad/s"})
    gyro_bias_rps: float = field(default=0.0, metadata={"help": "gyro bias on each axis, rad/s"})
    mag_noise_gauss: float = field(default=0.002, metadata={"help": "magnetometer noise sigma per sample, gauss"})

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v):
                raise ValueError(f"ImuConfig.{f.name} must be finite, got {v!r}")
        for name in ("accel_noise_mps2", "accel_drift_mps2_rts", "vib_mps2", "vib_freq_hz", "gyro_noise_rps",
                     "mag_noise_gauss"):  # fmt: skip
            if getattr(self, name) < 0.0:
                raise ValueError(f"ImuConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if not 2.0 * G_MPS2 <= self.clip_mps2 <= 64.0 * G_MPS2:
            raise ValueError(f"ImuConfig.clip_mps2 must be 2 g to 64 g, got {self.clip_mps2!r}")
        if not -0.5 < self.accel_scale < 0.5:
            raise ValueError(f"ImuConfig.accel_scale must be a fraction in (-0.5, 0.5), got {self.accel_scale!r}")
        if abs(self.accel_bias_mps2) > G_MPS2:
            raise ValueError(f"ImuConfig.accel_bias_mps2 must be within ±1 g, got {self.accel_bias_mps2!r}")
        if abs(self.gyro_bias_rps) > 1.0:
            raise ValueError(f"ImuConfig.gyro_bias_rps must be within ±1 rad/s, got {self.gyro_bias_rps!r}")
        if self.vib_mps2 > 0.0 and self.vib_freq_hz <= 0.0:
            raise ValueError("ImuConfig.vib_freq_hz must be > 0 for a vibration (vib_mps2 > 0)")


def _accel_wrong(v: tuple) -> tuple:
    return (v[0], v[1], v[2] + WRONG_ACCEL_MPS2)


def _gyro_wrong(v: tuple) -> tuple:
    return (v[0] + WRONG_GYRO_RPS, v[1] + WRONG_GYRO_RPS, v[2] + WRONG_GYRO_RPS)


def _mag_wrong(v: tuple) -> tuple:
    return (v[1], -v[0], v[2])  # the field of a heading 90° off: a plausible field, the wrong direction


def _rows_of(block: np.ndarray) -> Callable[[], tuple]:
    """The rows of a block one call at a time, as tuples of floats made as they are asked for (the block is one flat
    list: a row each would be a thousand lists at once)."""
    flat = iter(block.ravel().tolist())
    return zip(*[flat] * block.shape[1], strict=False).__next__


def _uniform3(limit: float):
    return lambda g, _v: tuple(float(x) for x in g.uniform(-limit, limit, 3))


class ImuModel:
    """``read(accel_up_mps2, k)`` at tick ``k`` gives (xacc, yacc, zacc, xgyro, ygyro, zgyro, xmag, ymag, zmag,
    fields_updated): m/s², rad/s, gauss, body FRD, HIL_SENSOR's bits. Call it once per tick, in tick order."""

    def __init__(self, config: ImuConfig, seed: int, dt_s: float, gravity_mps2: float = GRAVITY_MPS2) -> None:
        self.config = c = config
        self.seed, self.dt_s = seed, dt_s
        self.motors_on = True  # the caller's: vibration only while the motors turn
        self._zgain = -(1.0 + c.accel_scale)
        self._clip = c.clip_mps2

        def gen(sub: int, on: bool) -> np.random.Generator | None:
            return np.random.default_rng([IMU_STREAM, sub, seed]) if on else None

        self._accel_noise = gen(SUB_ACCEL_NOISE, c.accel_noise_mps2 > 0.0)
        self._drift_gen = gen(SUB_ACCEL_DRIFT, c.accel_drift_mps2_rts > 0.0)
        self._vib_gen = gen(SUB_VIBRATION, c.vib_mps2 > 0.0)
        self._gyro_noise = gen(SUB_GYRO_NOISE, c.gyro_noise_rps > 0.0)
        self._mag_noise = gen(SUB_MAG_NOISE, c.mag_noise_gauss > 0.0)
        b, gb = c.accel_bias_mps2, c.gyro_bias_rps
        # What a still airframe reads without noise (gravity on z, scale factor included), in HIL_SENSOR's order.
        self._base = np.array([b, b, b + self._zgain * gravity_mps2, gb, gb, gb, *EARTH_FIELD_GAUSS])
        self._drift = np.zeros(3)  # the random walk's value at the end of the last block
        self._phase = float(self._vib_gen.uniform(0.0, 2.0 * math.pi)) if self._vib_gen is not None else 0.0
        self._next_row: Callable[[], tuple] = iter(
            ()
        ).__next__  # the current block's rows, one per tick (empty: draw a block first)
        self._next_vib: Callable[[], tuple] | None = None  # the vibration's, beside them (None: no vibration)
        self.failures: tuple[SensorFailure, SensorFailure, SensorFailure] | None = None  # accel, gyro, mag
        self._failing = False

    def _refill(self) -> None:
        """The next BLOCK_TICKS ticks' errors, everything but the true specific force on z."""
        c, n = self.config, BLOCK_TICKS
        rows = np.broadcast_to(self._base, (n, 9)).copy()
        if self._accel_noise is not None:
            rows[:, 0:3] += c.accel_noise_mps2 * self._accel_noise.standard_normal((n, 3))
        if self._drift_gen is not None:
            steps = c.accel_drift_mps2_rts * math.sqrt(self.dt_s) * self._drift_gen.standard_normal((n, 3))
            walk = self._drift + np.cumsum(steps, axis=0)
            rows[:, 0:3] += walk
            self._drift = walk[-1].copy()
        if self._gyro_noise is not None:
            rows[:, 3:6] += c.gyro_noise_rps * self._gyro_noise.standard_normal((n, 3))
        if self._mag_noise is not None:
            rows[:, 6:9] += c.mag_noise_gauss * self._mag_noise.standard_normal((n, 3))
        rows[:, 0:2] = np.clip(rows[:, 0:2], -self._clip, self._clip)  # x and y change only with the vibration
        self._next_row = _rows_of(rows)
        if self._vib_gen is not None:
            step = 2.0 * math.pi * c.vib_freq_hz * self.dt_s
            phase = self._phase + np.cumsum(step * (1.0 + VIB_FREQ_JITTER * self._vib_gen.standard_normal(n)))
            self._phase = float(phase[-1] % (2.0 * math.pi))
            third = 2.0 * math.pi / 3.0
            vib = c.vib_mps2 * np.sin(np.stack([phase, phase + third, phase + 2.0 * third], axis=1))
            self._next_vib = _rows_of(vib)

    def read(self, accel_up_mps2: float, k: int) -> tuple:
        row: tuple
        try:
            row = self._next_row()
        except StopIteration:
            self._refill()
            row = self._next_row()
        ax, ay, az, gx, gy, gz, mx, my, mz = row
        az += self._zgain * accel_up_mps2
        lim = self._clip
        if self._next_vib is not None:
            vx, vy, vz = self._next_vib()  # drawn whether or not the motors turn: the sequence stays the same
            if self.motors_on:
                ax = min(max(ax + vx, -lim), lim)
                ay = min(max(ay + vy, -lim), lim)
                az += vz
        if az > lim:
            az = lim
        elif az < -lim:
            az = -lim
        if self._failing:
            return self._failed((ax, ay, az), (gx, gy, gz), (mx, my, mz), k)
        return (ax, ay, az, gx, gy, gz, mx, my, mz, ALL_FIELDS)

    def inject(self, sensor: int, failure_type: int, k: int) -> None:
        """Fail sensor ``sensor`` (0 gyro, 1 accelerometer, 2 magnetometer: MAVLink's FAILURE_UNIT_SENSOR_GYRO,
        _ACCEL, _MAG) with FAILURE_TYPE ``failure_type`` from tick ``k``."""
        if self.failures is None:
            g = np.random.default_rng([IMU_STREAM, SUB_GARBAGE, self.seed])
            dt = self.dt_s
            self.failures = (
                SensorFailure(g, dt, _accel_wrong, _uniform3(self._clip)),
                SensorFailure(g, dt, _gyro_wrong, _uniform3(GARBAGE_GYRO_RPS)),
                SensorFailure(g, dt, _mag_wrong, _uniform3(GARBAGE_MAG_GAUSS)),
            )
        self.failures[_INDEX[sensor]].set(failure_type, k)
        self._failing = any(f.type != OK for f in self.failures)

    def failure_type(self, sensor: int) -> int:
        """The FAILURE_TYPE sensor ``sensor`` (a FAILURE_UNIT, as :meth:`inject`) is in now (OK before any)."""
        return OK if self.failures is None else self.failures[_INDEX[sensor]].type

    def _failed(self, accel: tuple, gyro: tuple, mag: tuple, k: int) -> tuple:
        assert self.failures is not None
        out: list = []
        fields_updated = 0
        sensors = zip(self.failures, (accel, gyro, mag), (IMU_ACCEL_BITS, IMU_GYRO_BITS, IMU_MAG_BITS), strict=True)
        for failure, value, bits in sensors:
            v = failure.apply(value, k)
            if v is None:
                out += _NAN3
            else:
                out += v
                fields_updated |= bits
        out.append(fields_updated)
        return tuple(out)
