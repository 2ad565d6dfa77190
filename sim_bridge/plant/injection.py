"""Failures injected into the sim's sensors at run time (MAV_CMD_INJECT_FAILURE, forwarded by the autopilot).

The failure types are PX4's (``failure`` command, docs "System Failure Injection"): OK publishes as normal, OFF
stops publishing, STUCK reports the same value constantly, GARBAGE publishes random noise, WRONG publishes invalid
values that still look reasonable, SLOW publishes at a reduced rate, DELAYED publishes valid data with a
significant delay, INTERMITTENT publishes intermittently. The fault sits in the sensor, before the sim link, so
the autopilot sees what a real vehicle would. What each type does to each sensor here:

| type | barometer | GPS | rangefinder |
|---|---|---|---|
| STUCK | the pressure of the moment, held | the fix of the moment, held | the distance of the moment, held |
| GARBAGE | uniform 300 … 1100 hPa | altitude uniform −500 … 5000 m | uniform in its range |
| WRONG | pressure altitude ``WRONG_BARO_M`` high | altitude ``WRONG_GPS_M`` high | half the distance |
| SLOW | one report in ``SLOW_EVERY`` | one in ``SLOW_EVERY`` | one in ``SLOW_EVERY`` |
| DELAYED | ``DELAY_S`` late | ``DELAY_S`` late | ``DELAY_S`` late |
| INTERMITTENT | ``INTERMIT_S`` on, ``INTERMIT_S`` off | the same | the same |

The IMU's three sensors (:mod:`.imu`; each fails on its own, its values a triple of axes):

| type | accelerometer | gyro | magnetometer |
|---|---|---|---|
| OFF | bits clear, NaN | bits clear, NaN | bits clear, NaN |
| STUCK | the three axes of the moment, held | the same | the same |
| GARBAGE | each axis uniform within the clipping range | each axis uniform ±2000 °/s | each axis uniform ±4 gauss |
| WRONG | z ``WRONG_ACCEL_MPS2`` more (lighter) | ``WRONG_GYRO_RPS`` on each axis | the field of a heading 90° off |
| SLOW, DELAYED, INTERMITTENT | as above (bits clear when nothing is published) | the same | the same |

A barometer that does not publish still leaves SCALED_PRESSURE in the frame (it carries the sim's clock), with a
NaN pressure, as the scheduled ``--baro-fail-at`` fault does; an IMU sensor that does not publish leaves HIL_SENSOR
in the frame with its ``fields_updated`` bits clear and NaN values. Randomness (GARBAGE) from the injected
generator (the IMU's from a sub-stream of its own).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

OK, OFF, STUCK, GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT = range(8)  # MAVLink FAILURE_TYPE
TYPE_NAMES = ("OK", "OFF", "STUCK", "GARBAGE", "WRONG", "SLOW", "DELAYED", "INTERMITTENT")
SLOW_EVERY = 5
DELAY_S = 1.0
INTERMIT_S = 1.0
WRONG_BARO_M = 15.0
WRONG_GPS_M = 30.0


class SensorFailure:
    """The failure of one sensor: ``set(type, k)`` at tick ``k``; ``apply(value, k)`` on each tick the sensor reports
    gives what it publishes (None: nothing). ``wrong`` and ``garbage`` make the sensor's wrong and random values."""

    def __init__(self, rng: np.random.Generator, dt_s: float, wrong: Callable[[Any], Any],
                 garbage: Callable[[np.random.Generator, Any], Any]) -> None:  # fmt: skip
        self.rng = rng
        self.dt_s = dt_s
        self.wrong, self.garbage = wrong, garbage
        self.type = OK
        self._since_k = 0
        self._n = 0
        self._stuck: Any = None
        self._delayed: deque = deque()

    def set(self, failure_type: int, k: int) -> None:
        self.type = failure_type
        self._since_k = k
        self._n = 0
        self._stuck = None
        self._delayed.clear()

    def apply(self, value: Any, k: int) -> Any:
        t = self.type
        if t == OK:
            return value
        if t == OFF:
            return None
        if t == STUCK:
            if self._stuck is None:
                self._stuck = value
            return self._stuck
        if t == GARBAGE:
            return self.garbage(self.rng, value)
        if t == WRONG:
            return self.wrong(value)
        if t == SLOW:
            self._n += 1
            return value if (self._n - 1) % SLOW_EVERY == 0 else None
        if t == DELAYED:
            self._delayed.append((k + round(DELAY_S / self.dt_s), value))
            if self._delayed[0][0] <= k:
                return self._delayed.popleft()[1]
            return None
        # INTERMITTENT: on for INTERMIT_S, off for INTERMIT_S, from the moment it was set.
        on = int((k - self._since_k) * self.dt_s / INTERMIT_S) % 2 == 0
        return value if on else None


def baro_failure(rng: np.random.Generator, dt_s: float) -> SensorFailure:
    """For pressures (hPa): WRONG reads WRONG_BARO_M higher (about 0.12 hPa per metre near the ground)."""
    return SensorFailure(rng, dt_s, lambda p: p - WRONG_BARO_M * 0.1201, lambda g, _p: float(g.uniform(300.0, 1100.0)))


def rng_failure(rng: np.random.Generator, dt_s: float, min_m: float, max_m: float) -> SensorFailure:
    """For distances (m, NaN out of range): WRONG reads half; GARBAGE anywhere in the range."""
    return SensorFailure(rng, dt_s, lambda d: d * 0.5 if math.isfinite(d) else d,
                         lambda g, _d: float(g.uniform(min_m, max_m)))  # fmt: skip


def gps_failure(rng: np.random.Generator, dt_s: float) -> SensorFailure:
    """For GPS fixes (:class:`~.gps.GpsFixSample`): WRONG reads WRONG_GPS_M high; GARBAGE any altitude."""
    return SensorFailure(rng, dt_s, lambda f: f._replace(alt_mm=f.alt_mm + int(WRONG_GPS_M * 1000)),
                         lambda g, f: f._replace(alt_mm=int(g.uniform(-500.0, 5000.0) * 1000)))  # fmt: skip
