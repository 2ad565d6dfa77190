"""Altitude Kalman filter: state x = [alt_m, climb_mps], barometric altitude measurements.

Configured from the paper's continuous design (Q = 0.1·I, R = 0.01, section 3) and discretised for the
loop's dt, so that its steady-state gain divided by dt tends to the continuous LQE gain K = [3.8608, 2.4528]
as dt shrinks.

Like PX4's ekf2 aiding sources it exposes ``predict(dt_s, u)`` and ``fuse_baro(alt_m, var_m2)`` and returns
a small status record; an innovation whose normalised square exceeds the gate is rejected and counted.

The equations are filterpy's ``KalmanFilter.predict`` / ``update`` (Joseph form) written out for two
states and a measurement of the first, in Python floats: numpy's small-matrix calls cost several times more
per tick, and far more on a cold cache after a realtime sleep (docs/performance.md). tests/unit/test_estimator.py holds
them to filterpy's numbers, tick by tick, through resets, rejections, missing samples and dt changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .design import LinearModel, discretise, linearise
from .errors import ConfigError
from .hotpath import new_record
from .model import VehicleModel


@dataclass(frozen=True)
class KfConfig:
    """Continuous noise intensities and gating.

    ``q_alt``/``q_climb``: process noise intensity on each state (paper: Q = 0.1·I; units m²/s and m²/s³).
    ``r_alt``: continuous measurement intensity (paper: 0.01, m²·s); sampled at dt its variance is r_alt/dt.
    ``gate_nis``: reject a measurement whose innovation² / S exceeds this (25 = 5 sigma).
    ``reset_after_s``: after measurements have been rejected continuously this long, reset to them
    (a real step, e.g. a re-zeroed barometer, must not be locked out forever).
    """

    q_alt: float = 0.1
    q_climb: float = 0.1
    r_alt: float = 0.01
    gate_nis: float = 25.0
    reset_after_s: float = 3.0
    init_var_alt_m2: float = 1.0
    init_var_climb_m2s2: float = 1.0

    def __post_init__(self) -> None:
        for name in (
            "q_alt",
            "q_climb",
            "r_alt",
            "gate_nis",
            "reset_after_s",
            "init_var_alt_m2",
            "init_var_climb_m2s2",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"KfConfig.{name} must be a positive finite number, got {v!r}")


class Estimate(NamedTuple):
    """The filter's output at one instant. ``valid`` is false until the filter has fused a measurement.

    Per-tick records are NamedTuples: immutable like a frozen dataclass, and cheaper to build."""

    alt_m: float
    climb_mps: float
    var_alt_m2: float
    var_climb_m2s2: float
    valid: bool


class EstimatorStatus(NamedTuple):
    """One fusion attempt: innovation (m), its variance S (m²), test ratio = innovation²/S ÷ gate."""

    innovation_m: float
    innovation_var_m2: float
    test_ratio: float
    accepted: bool
    rejected_count: int
    reset: bool = False


class _Discrete(NamedTuple):
    """The discrete model for one dt as plain floats: F (row-major), B_d, Q_d (upper triangle), R_d."""

    f00: float
    f01: float
    f10: float
    f11: float
    b0: float
    b1: float
    q00: float
    q01: float
    q11: float
    r: float


class AltitudeKF:
    """Linear Kalman filter on the hover-linearised model (paper eq. 4–6)."""

    def __init__(self, model: VehicleModel, config: KfConfig | None = None) -> None:
        self.model = model
        self.config = config or KfConfig()
        self.lin: LinearModel = linearise(model)
        if not np.array_equal(self.lin.C, [[1.0, 0.0]]):
            raise ConfigError(f"AltitudeKF measures altitude: C must be [[1, 0]], got {self.lin.C.tolist()}")
        # δu → acceleration through the exact thrust (see equivalent_input), folded into two constants.
        self._du_scale = 1.0 / (2.0 * model.thrust_coeff_n * self.lin.u_eq)
        self._dt_cache: dict[float, _Discrete] = {}
        self._mats_dt: float | None = None  # the dt of the last matrices asked for, and them
        self._mats: _Discrete | None = None
        self.rejected_count = 0
        self._rejected_for_s = 0.0
        self._last_dt_s = 0.01
        self.fused_count = 0
        self._est: Estimate | None = None
        self.reset(0.0)

    # -- configuration -------------------------------------------------------------------------------
    def set_config(self, config: KfConfig) -> None:
        """Apply new noise settings (live tuning); the state and covariance are kept."""
        self.config = config
        self._dt_cache.clear()
        self._mats_dt = None

    def _discretise(self, dt_s: float):
        """(F, B_d, Q_d, R_d) as numpy arrays for this dt and the current noise settings."""
        return discretise(self.lin, np.diag([self.config.q_alt, self.config.q_climb]), self.config.r_alt, dt_s)

    def _matrices(self, dt_s: float) -> _Discrete:
        mats = self._mats
        if dt_s == self._mats_dt and mats is not None:  # the same dt as last time: every tick at a fixed rate
            return mats
        key = round(dt_s, 9)
        mats = self._dt_cache.get(key)
        if mats is None:
            F, B, Q, R = self._discretise(dt_s)
            mats = _Discrete(
                *(
                    float(v)
                    for v in (F[0, 0], F[0, 1], F[1, 0], F[1, 1], B[0, 0], B[1, 0], Q[0, 0], Q[0, 1], Q[1, 1], R[0, 0])
                )
            )
            if len(self._dt_cache) > 64:
                self._dt_cache.clear()
            self._dt_cache[key] = mats
        self._mats_dt, self._mats = dt_s, mats
        return mats

    # -- state ---------------------------------------------------------------------------------------
    def reset(self, alt_m: float, climb_mps: float = 0.0) -> None:
        """Restart at a known state with the initial covariance; the fused count restarts too."""
        self.x0, self.x1 = float(alt_m), float(climb_mps)
        self.p00, self.p01, self.p11 = self.config.init_var_alt_m2, 0.0, self.config.init_var_climb_m2s2
        self._est = None
        self._rejected_for_s = 0.0
        self.fused_count = 0

    @property
    def estimate(self) -> Estimate:
        # Asked for several times a tick (core, telemetry, log): built once per change.
        est = self._est
        if est is None or est.valid != (self.fused_count > 0):
            est = self._est = new_record(Estimate, (self.x0, self.x1, self.p00, self.p11, self.fused_count > 0))
        return est

    @property
    def P(self) -> np.ndarray:
        return np.array([[self.p00, self.p01], [self.p01, self.p11]])

    def equivalent_input(self, u: float) -> float:
        """δu for the linear model that gives the same acceleration as the thrust k_u·u² (eq. 12).

        The paper's filter uses δu = u − u_eq; this maps u through the exact thrust so the linear filter
        stays right far from hover (e.g. u = 0 is −g, not −2g). At u = u_eq both agree to first order.
        """
        return (self.model.thrust_n(u) - self.model.weight_n) * self._du_scale

    def predict(self, dt_s: float, u: float, accel_mps2: float = 0.0) -> None:
        """x = F·x + B_d·δu, P = F·P·Fᵀ + Q_d, for this dt, with the commanded motor input ``u``; ``accel_mps2`` is a
        known acceleration beyond the thrust's (the disturbance observer's estimate; 0 in the paper's filter)."""
        m = self._mats
        if dt_s != self._mats_dt or m is None:
            m = self._matrices(dt_s)
        self._last_dt_s = dt_s
        model = self.model
        du = (model.thrust_coeff_n * u * u - model.weight_n) * self._du_scale  # equivalent_input(u), written out
        if accel_mps2:
            du += model.mass_kg * accel_mps2 * self._du_scale
        f00, f01, f10, f11, b0, b1, q00, q01, q11, _ = m  # one unpacking, not a field lookup per use
        x0, x1 = self.x0, self.x1
        self.x0 = f00 * x0 + f01 * x1 + b0 * du
        self.x1 = f10 * x0 + f11 * x1 + b1 * du
        p00, p01, p11 = self.p00, self.p01, self.p11
        a00, a01 = f00 * p00 + f01 * p01, f00 * p01 + f01 * p11  # F·P
        a10, a11 = f10 * p00 + f11 * p01, f10 * p01 + f11 * p11
        self.p00 = a00 * f00 + a01 * f01 + q00
        self.p01 = a00 * f10 + a01 * f11 + q01
        self.p11 = a10 * f10 + a11 * f11 + q11
        self._est = None

    def fuse_baro(self, alt_m: float, var_m2: float | None = None) -> EstimatorStatus:
        """Fuse one barometric altitude. ``var_m2`` defaults to the design's r_alt / dt.

        Non-finite measurements are refused (counted as rejected). An innovation whose normalised square
        exceeds ``gate_nis`` is rejected; after ``reset_after_s`` of continuous rejection the filter resets to
        the measurement. An accepted one is fused in Joseph form, P = (I − K·H)·P·(I − K·H)ᵀ + K·R·Kᵀ.
        """
        if var_m2 is None:
            mats = self._mats
            r = (mats if self._last_dt_s == self._mats_dt and mats is not None else self._matrices(self._last_dt_s)).r
        else:
            r = float(var_m2)
        if not math.isfinite(alt_m):
            self.rejected_count += 1
            return EstimatorStatus(math.nan, math.nan, math.inf, False, self.rejected_count)
        p00, p01, p11 = self.p00, self.p01, self.p11
        y = alt_m - self.x0
        s = p00 + r
        ratio = (y * y / s) / self.config.gate_nis
        if ratio > 1.0:
            self.rejected_count += 1
            self._rejected_for_s += self._last_dt_s
            if self._rejected_for_s >= self.config.reset_after_s:
                self.reset(alt_m, self.x1)
                self.fused_count = 1
                return EstimatorStatus(y, s, ratio, False, self.rejected_count, reset=True)
            return EstimatorStatus(y, s, ratio, False, self.rejected_count)
        k0, k1 = p00 / s, p01 / s
        self.x0 += k0 * y
        self.x1 += k1 * y
        a, b = 1.0 - k0, -k1  # I − K·H = [[a, 0], [b, 1]] with H = [1, 0]
        self.p00 = a * a * p00 + k0 * k0 * r
        self.p01 = a * (b * p00 + p01) + k0 * k1 * r
        self.p11 = b * b * p00 + 2.0 * b * p01 + p11 + k1 * k1 * r
        self._est = None
        self._rejected_for_s = 0.0
        self.fused_count += 1
        return new_record(EstimatorStatus, (y, s, ratio, True, self.rejected_count, False))

    def steady_state_gain(self, dt_s: float) -> np.ndarray:
        """The discrete steady-state Kalman gain (2, 1) for this dt (from the discrete Riccati equation)."""
        import scipy.linalg

        F, _, Q_d, R_d = self._discretise(dt_s)
        H = self.lin.C
        P = scipy.linalg.solve_discrete_are(F.T, H.T, Q_d, R_d)
        return P @ H.T @ np.linalg.inv(H @ P @ H.T + R_d)
