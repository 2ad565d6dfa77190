"""Four-state altitude filter predicting from the accelerometer: x = [alt_m, climb_mps, baro_bias_m, accel_bias_mps2].

ArduPilot's EKF3 and PX4's EKF2 integrate the IMU's delta-velocities and correct with the barometer, GPS and the
rangefinder; this is their vertical axis. The measured vertical acceleration (up) is the specific force less
gravity, ``a_m = −zacc − g`` (``zacc`` body FRD, level: −g at rest), and the accelerometer's bias is a state, so
the true acceleration is ``a_m − accel_bias``. With a sample interval ``dt`` held constant over it (the IMU's
delta-velocity):

    alt'  = alt + dt·climb + dt²/2·(a_m − b_a)        F = [[1, dt, 0, −dt²/2],
    climb' = climb + dt·(a_m − b_a)                        [0,  1, 0, −dt   ],
    b_baro' = b_baro,  b_a' = b_a                          [0,  0, 1,  0    ],
                                                           [0,  0, 0,  1    ]],  B = [dt²/2, dt, 0, 0]ᵀ

Process noise as EKF3 sets it (``EK3_ACC_P_NSE``, ``EK3_ABIAS_P_NSE``; here ``KF_ACC_NSE``, ``KF_ABIAS_NSE``):
the accelerometer's noise ``σ_a`` (m/s²) is a delta-velocity variance (σ_a·dt)² per step, entering the altitude
through the same step (Q = (σ_a·dt)²·g·gᵀ, g = [dt/2, 1, 0, 0]); the bias's random walk ``σ_b`` (m/s³) adds
(σ_b·dt)² to its variance per step; the barometer's offset a random walk of intensity ``q_bias`` (m²/s), as in
the three-state filter (0 without another height source: the barometer is then the height reference, as EKF3's
primary height source has no offset state, and the altitude's variance stays bounded).

Measurements and their rules are :class:`~autopilot.core.fusion.AltitudeKF3`'s: the barometer measures
``alt + b_baro`` (``fuse_baro``: the gate, the counters, the reset after ``reset_after_s`` of rejections, the bias
reset while ``aided``), GPS altitude and the rangefinder ``alt`` (``fuse_height``, delayed against the history
``keep_history`` keeps; ``reset_height``), so :mod:`.alt_sources` fuses into either. ``fuse_climb`` measures the
climb rate: the zero-velocity update on the ground (EKF3 and EKF2 fuse zero velocity while landed).

The equations are filterpy's ``KalmanFilter.predict`` / ``update`` written out for four states and one scalar
measurement at a time, in Python floats (the update in Joseph form expanded for a scalar measurement:
P − K·vᵀ − v·Kᵀ + s·K·Kᵀ with v = P·Hᵀ, s = H·P·Hᵀ + r). tests/unit/test_imu_filter.py holds them to filterpy's
numbers tick by tick.
"""

from __future__ import annotations

import math
from collections import deque
from typing import overload

import numpy as np

from .errors import ConfigError
from .estimator import Estimate, EstimatorStatus, KfConfig
from .fusion import HeightGate, history
from .hotpath import new_record


class ImuAltitudeKF:
    """``predict(dt_s, accel_up_mps2)`` with the measured vertical acceleration (−zacc − g), then ``fuse_baro``,
    ``fuse_height``, ``fuse_climb``. ``config``: the barometer's noise (its variance r_alt/dt), gate, reset time and
    the initial altitude and climb variances, as the model filters'."""

    def __init__(self, config: KfConfig, acc_nse_mps2: float, abias_nse_mps3: float, q_bias: float = 0.0,
                 init_var_bias_m2: float = 0.01, init_var_abias: float = 0.25) -> None:  # fmt: skip
        for name, v, zero_ok in (("acc_nse_mps2", acc_nse_mps2, False), ("abias_nse_mps3", abias_nse_mps3, True),
                                 ("q_bias", q_bias, True), ("init_var_bias_m2", init_var_bias_m2, False),
                                 ("init_var_abias", init_var_abias, False)):  # fmt: skip
            if not (math.isfinite(v) and (v >= 0.0 if zero_ok else v > 0.0)):
                raise ConfigError(f"ImuAltitudeKF: {name} must be a finite number > 0, got {v!r}")
        self.config = config
        self.acc_nse_mps2, self.abias_nse_mps3, self.q_bias = acc_nse_mps2, abias_nse_mps3, q_bias
        self.init_var_bias_m2, self.init_var_abias = init_var_bias_m2, init_var_abias
        self._hist: deque[float] | None = None  # alt − corrections so far, one a prediction (as AltitudeKF3's)
        self._corr_m = 0.0
        self.aided = False
        self.rejected_count = 0
        self._rejected_for_s = 0.0
        self._last_dt_s = 0.01
        self._step_terms(0.01)
        self.fused_count = 0
        self._est: Estimate | None = None
        # The covariance's work left for settle() (see there): the last update's rest, the next tick's prediction.
        self._rest: tuple[float, ...] | None = None
        self._prior: tuple[float, float, float, float, float, float, float, float, float, float] | None = None
        self.x3 = 0.0
        self.reset(0.0)

    # -- configuration -------------------------------------------------------------------------------
    def set_config(self, config: KfConfig) -> None:
        """Apply new barometer noise and gate settings (live tuning); the state and covariance are kept."""
        self.config = config

    # -- state ---------------------------------------------------------------------------------------
    def reset(self, alt_m: float, climb_mps: float = 0.0, bias_m: float = 0.0, accel_bias_mps2: float = 0.0) -> None:
        """Restart at a known state with the initial covariance; the fused count restarts too."""
        cfg = self.config
        self.x0, self.x1, self.x2, self.x3 = float(alt_m), float(climb_mps), float(bias_m), float(accel_bias_mps2)
        self.p00, self.p11, self.p22 = cfg.init_var_alt_m2, cfg.init_var_climb_m2s2, self.init_var_bias_m2
        self.p33 = self.init_var_abias
        self.p01 = self.p02 = self.p03 = self.p12 = self.p13 = self.p23 = 0.0
        self._est = None
        self._rest = self._prior = None
        self._rejected_for_s = 0.0
        self.fused_count = 0
        if self._hist is not None:
            self._hist.clear()
        self._corr_m = 0.0

    def keep_history(self, ticks: int) -> None:
        """Keep the last ``ticks`` predicted altitudes (0: none) for delayed measurements."""
        self._hist = history(self._hist, ticks)

    @property
    def estimate(self) -> Estimate:
        est = self._est
        if est is None or est.valid != (self.fused_count > 0):
            est = self._est = new_record(Estimate, (self.x0, self.x1, self.p00, self.p11, self.fused_count > 0))
        return est

    @property
    def bias_m(self) -> float:
        return self.x2

    @property
    def var_bias_m2(self) -> float:
        self._settled()
        return self.p22

    @property
    def accel_bias_mps2(self) -> float:
        return self.x3

    @property
    def x(self) -> np.ndarray:
        return np.array([self.x0, self.x1, self.x2, self.x3])

    @property
    def P(self) -> np.ndarray:
        self._settled()
        rows = ((self.p00, self.p01, self.p02, self.p03), (self.p01, self.p11, self.p12, self.p13),
                (self.p02, self.p12, self.p22, self.p23), (self.p03, self.p13, self.p23, self.p33))  # fmt: skip
        return np.array(rows)

    # -- propagation ---------------------------------------------------------------------------------
    def _step_terms(self, dt: float) -> None:
        """The terms of a prediction over ``dt`` that depend on it alone (the interval is the tick's: it seldom
        changes), each computed as the prediction's expression computes it: dt²/2 and Q's terms."""
        self._last_dt_s = dt
        qv = (self.acc_nse_mps2 * dt) ** 2  # the delta-velocity's variance, g = [dt/2, 1, 0, 0]
        self._terms = (0.5 * dt * dt, 0.25 * dt * dt * qv, 0.5 * dt * qv, qv, self.q_bias * dt,
                       (self.abias_nse_mps3 * dt) ** 2)  # fmt: skip

    def predict(self, dt_s: float, accel_up_mps2: float) -> None:
        """x = F·x + B·a_m, P = F·P·Fᵀ + Q over ``dt_s`` with the measured vertical acceleration (m/s², up)."""
        self.predict_fuse_baro(dt_s, accel_up_mps2, None)

    @overload
    def predict_fuse_baro(self, dt_s: float, accel_up_mps2: float, alt_m: float) -> EstimatorStatus: ...
    @overload
    def predict_fuse_baro(self, dt_s: float, accel_up_mps2: float, alt_m: None) -> None: ...
    def predict_fuse_baro(self, dt_s: float, accel_up_mps2: float, alt_m: float | None) -> EstimatorStatus | None:
        """``predict(dt_s, accel_up_mps2)``, then with a finite barometric altitude ``alt_m`` ``fuse_baro(alt_m)``
        (its status; None without a sample): the same arithmetic, in one frame. Every tick with an IMU does both, so
        the state and covariance stay in locals from the prediction to the update and are stored once. The predicted
        covariance is the one :meth:`settle` made after the last tick's command when the interval is the same, and
        the update leaves most of the covariance's arithmetic to it (the state and the estimate's variances are
        exact at once)."""
        dt = dt_s
        if self._rest is not None:  # the last update's covariance, not completed by a settle() since
            self._complete()
        prior = self._prior
        self._prior = None
        if prior is None or dt != self._last_dt_s:
            if dt != self._last_dt_s:
                self._step_terms(dt)
            prior = self._propagate()
        p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = prior
        h2 = self._terms[0]
        x1, x2, x3 = self.x1, self.x2, self.x3
        a = accel_up_mps2 - x3
        x0 = self.x0 + (dt * x1 + h2 * a)
        x1 = x1 + dt * a
        if self._hist is not None:
            self._hist.append(x0 - self._corr_m)
        if alt_m is not None:  # a finite sample (the caller's check)
            return self._fuse_baro_on(alt_m, self.config.r_alt / self._last_dt_s, x0, x1, x2, x3, p00, p01, p02, p03,
                                      p11, p12, p13, p22, p23, p33)  # fmt: skip
        self._store(x0, x1, x2, x3, p00, p01, p02, p03, p11, p12, p13, p22, p23, p33)
        return None

    def _propagate(self) -> tuple[float, float, float, float, float, float, float, float, float, float]:
        """F·P·Fᵀ + Q over the interval of ``_terms`` from the stored covariance (complete): (p00, p01, p02, p03, p11,
        p12, p13, p22, p23, p33). F's three off-diagonal terms are dt, −dt²/2 and −dt: M = F·P by rows, then M·Fᵀ by
        columns (m02 is the new p02, m03 = p03, m13 = p13)."""
        dt = self._last_dt_s
        h2, q00, q01, q11, q22, q33 = self._terms
        p01, p03, p12, p13, p23, p33 = self.p01, self.p03, self.p12, self.p13, self.p23, self.p33
        m00 = self.p00 + dt * p01 - h2 * p03
        m01 = p01 + dt * self.p11 - h2 * p13
        p02 = self.p02 + dt * p12 - h2 * p23
        p03 = p03 + dt * p13 - h2 * p33
        m13 = p13 - dt * p33
        return (m00 + dt * m01 - h2 * p03 + q00, m01 - dt * p03 + q01, p02, p03, self.p11 - dt * p13 - dt * m13 + q11,
                p12 - dt * p23, m13, self.p22 + q22, p23, p33 + q33)  # fmt: skip

    def settle(self) -> None:
        """The covariance work that no estimate of this tick needs, done after the command is sent (the core's
        ``finish``): the last update's covariance completed, and the next tick's prediction of it, which the next
        :meth:`predict_fuse_baro` takes if its interval is the same. A covariance depends on no measurement's value,
        so the arithmetic is the same, only later; anything that reads or changes it completes it first."""
        if self._rest is not None:
            self._complete()
        if self._prior is None:
            self._prior = self._propagate()

    def _settled(self) -> None:
        """Before the covariance is read or changed elsewhere than in the tick's prediction: complete it, and drop
        the prediction made from it."""
        if self._rest is not None:
            self._complete()
        self._prior = None

    def _store(self, x0: float, x1: float, x2: float, x3: float, p00: float, p01: float, p02: float, p03: float,
               p11: float, p12: float, p13: float, p22: float, p23: float, p33: float) -> None:  # fmt: skip
        self.x0, self.x1, self.x2, self.x3 = x0, x1, x2, x3
        self.p00, self.p01, self.p02, self.p03, self.p11 = p00, p01, p02, p03, p11
        self.p12, self.p13, self.p22, self.p23, self.p33 = p12, p13, p22, p23, p33
        self._est = None

    # -- fusion --------------------------------------------------------------------------------------
    def _update(self, y: float, v0: float, v1: float, v2: float, v3: float, s: float) -> None:
        """The scalar update for innovation ``y`` with v = P·Hᵀ and s = H·P·Hᵀ + r."""
        self._apply(y, v0, v1, v2, v3, s, self.x0, self.x1, self.x2, self.x3, self.p00, self.p01, self.p02,
                    self.p03, self.p11, self.p12, self.p13, self.p22, self.p23, self.p33)  # fmt: skip

    def _apply(self, y: float, v0: float, v1: float, v2: float, v3: float, s: float, x0: float, x1: float, x2: float,
               x3: float, p00: float, p01: float, p02: float, p03: float, p11: float, p12: float, p13: float,
               p22: float, p23: float, p33: float) -> None:  # fmt: skip
        """:meth:`_update` on the state and covariance given (the filter's, or the prediction's not yet stored),
        storing the result: the state, the altitude's and the climb's variances (the estimate's) now, the rest of the
        covariance by :meth:`_complete` when it is next read or the tick settles. ``a = a + e`` is one bytecode
        fewer than ``a += e`` (the same float)."""
        k0 = v0 / s
        k1 = v1 / s
        k2 = v2 / s
        k3 = v3 / s
        self.x0 = x0 + k0 * y
        self.x1 = x1 + k1 * y
        self.x2 = x2 + k2 * y
        self.x3 = x3 + k3 * y
        # Joseph form for a scalar measurement: P − K·vᵀ − v·Kᵀ + s·K·Kᵀ (s·kᵢ·kⱼ evaluated as (s·kᵢ)·kⱼ).
        self.p00 = p00 + (s * k0 * k0 - 2.0 * k0 * v0)
        self.p11 = p11 + (s * k1 * k1 - 2.0 * k1 * v1)
        self._rest = (k0, k1, k2, k3, v0, v1, v2, v3, s, p01, p02, p03, p12, p13, p22, p23, p33)
        self._est = None
        self._corr_m = self._corr_m + k0 * y

    def _complete(self) -> None:
        """The rest of the last update's Joseph form (:meth:`_apply`), stored."""
        assert self._rest is not None
        k0, k1, k2, k3, v0, v1, v2, v3, s, p01, p02, p03, p12, p13, p22, p23, p33 = self._rest
        self._rest = None
        sk0 = s * k0
        sk1 = s * k1
        self.p01 = p01 + (sk0 * k1 - k0 * v1 - v0 * k1)
        self.p02 = p02 + (sk0 * k2 - k0 * v2 - v0 * k2)
        self.p03 = p03 + (sk0 * k3 - k0 * v3 - v0 * k3)
        self.p12 = p12 + (sk1 * k2 - k1 * v2 - v1 * k2)
        self.p13 = p13 + (sk1 * k3 - k1 * v3 - v1 * k3)
        self.p22 = p22 + (s * k2 * k2 - 2.0 * k2 * v2)
        self.p23 = p23 + (s * k2 * k3 - k2 * v3 - v2 * k3)
        self.p33 = p33 + (s * k3 * k3 - 2.0 * k3 * v3)

    def fuse_baro(self, alt_m: float, var_m2: float | None = None) -> EstimatorStatus:
        """Fuse one barometric altitude (H = [1, 0, 1, 0]); ``var_m2`` defaults to r_alt / dt. Gate, counters and
        the reset after ``reset_after_s`` of rejections as AltitudeKF3's: the reset keeps both biases and the climb
        and moves the altitude to alt_m − bias; while ``aided`` it keeps the altitude and resets the baro bias."""
        self._settled()
        cfg = self.config
        r = cfg.r_alt / self._last_dt_s if var_m2 is None else float(var_m2)
        if not math.isfinite(alt_m):
            self.rejected_count += 1
            return EstimatorStatus(math.nan, math.nan, math.inf, False, self.rejected_count)
        return self._fuse_baro_on(alt_m, r, self.x0, self.x1, self.x2, self.x3, self.p00, self.p01, self.p02,
                                  self.p03, self.p11, self.p12, self.p13, self.p22, self.p23, self.p33)  # fmt: skip

    def _fuse_baro_on(self, alt_m: float, r: float, x0: float, x1: float, x2: float, x3: float, p00: float,
                      p01: float, p02: float, p03: float, p11: float, p12: float, p13: float, p22: float, p23: float,
                      p33: float) -> EstimatorStatus:  # fmt: skip
        """:meth:`fuse_baro` of a finite sample with variance ``r`` on the state and covariance given (the filter's,
        or a prediction's not yet stored): the gate, then the update or the rejection, the result stored."""
        v0 = p00 + p02
        v1 = p01 + p12
        v2 = p02 + p22
        v3 = p03 + p23
        y = alt_m - x0 - x2
        s = v0 + v2 + r
        ratio = (y * y / s) / self.config.gate_nis
        if ratio > 1.0:
            self._store(x0, x1, x2, x3, p00, p01, p02, p03, p11, p12, p13, p22, p23, p33)
            return self._rejected(alt_m, y, s, ratio)
        self._apply(y, v0, v1, v2, v3, s, x0, x1, x2, x3, p00, p01, p02, p03, p11, p12, p13, p22, p23, p33)
        self.fused_count = self.fused_count + 1
        self._rejected_for_s = 0.0
        return new_record(EstimatorStatus, (y, s, ratio, True, self.rejected_count, False))

    def _rejected(self, alt_m: float, y: float, s: float, ratio: float) -> EstimatorStatus:
        """The barometer's sample failed the gate: count it, and after ``reset_after_s`` of rejections reset."""
        cfg = self.config
        self.rejected_count += 1
        self._rejected_for_s += self._last_dt_s
        if self._rejected_for_s >= cfg.reset_after_s:
            self._rejected_for_s = 0.0
            if self.aided:  # another source holds the altitude: the barometer's offset is what moved
                self.x2 = alt_m - self.x0
                self.p02, self.p12, self.p22, self.p23 = 0.0, 0.0, self.init_var_bias_m2, 0.0
                self._est = None
            else:
                self.reset(alt_m - self.x2, self.x1, self.x2, self.x3)
                self.fused_count = 1
            return EstimatorStatus(y, s, ratio, False, self.rejected_count, reset=True)
        return EstimatorStatus(y, s, ratio, False, self.rejected_count)

    def fuse_height(self, z_m: float, gate: HeightGate, delay_ticks: int = 0, fuse: bool = True) -> EstimatorStatus:
        """Fuse a measurement of the altitude itself (H = [1, 0, 0, 0]) as AltitudeKF3.fuse_height does: variance
        ``gate.var_m2``, its gate, ``delay_ticks`` predictions late; ``fuse`` False only tests it."""
        if not math.isfinite(z_m):
            return EstimatorStatus(math.nan, math.nan, math.inf, False, 0)
        self._settled()
        then = self.x0
        hist = self._hist
        if delay_ticks > 0 and hist:
            then = hist[max(len(hist) - 1 - delay_ticks, 0)] + self._corr_m
        y = z_m - then
        s = self.p00 + gate.var_m2
        ratio = (y * y / s) / gate.gate_nis
        if ratio > 1.0 or not fuse:
            return EstimatorStatus(y, s, ratio, False, 0)
        self._update(y, self.p00, self.p01, self.p02, self.p03, s)
        self.fused_count += 1
        return EstimatorStatus(y, s, ratio, True, 0)

    def fuse_climb(self, climb_mps: float, var_m2s2: float) -> None:
        """Fuse a measurement of the climb rate (H = [0, 1, 0, 0], variance ``var_m2s2``): zero on the ground. Not
        counted in ``fused_count`` (the convergence counts heights)."""
        self._settled()
        p11 = self.p11
        self._update(climb_mps - self.x1, self.p01, p11, self.p12, self.p13, p11 + var_m2s2)

    def reset_height(self, z_m: float, var_m2: float) -> float:
        """Set the altitude to a direct measurement of it, moving the baro bias the other way so alt + bias is kept
        (AltitudeKF3.reset_height); the accelerometer bias keeps its covariance with alt + bias. Returns the step."""
        self._settled()
        delta = z_m - self.x0
        v = self.p00 + 2.0 * self.p02 + self.p22  # var(alt + bias), kept
        c = self.p01 + self.p12  # cov(alt + bias, climb), kept
        c3 = self.p03 + self.p23  # cov(alt + bias, accel bias), kept
        self.x0 = z_m
        self.x2 -= delta
        self.p00, self.p01, self.p02, self.p03 = var_m2, 0.0, -var_m2, 0.0
        self.p12, self.p23 = c, c3
        self.p22 = v + var_m2
        self._corr_m += delta
        self._est = None
        return delta
