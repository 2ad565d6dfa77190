"""Altitude Kalman filter: state x = [alt_m, climb_mps], barometric altitude measurements.

The runtime filter is filterpy's :class:`~filterpy.kalman.KalmanFilter`, configured from the paper's
continuous design (Q = 0.1·I, R = 0.01, section 3) and discretised for the loop's dt, so that its
steady-state gain divided by dt tends to the continuous LQE gain K = [3.8608, 2.4528] as dt shrinks.

Like PX4's ekf2 aiding sources it exposes ``predict(dt_s, u)`` and ``fuse_baro(alt_m, var_m2)`` and returns
a small status record; an innovation whose normalised square exceeds the gate is rejected and counted.

The model is time-invariant at a fixed dt, so P converges. Once an update leaves P where the previous one did
(to rounding, ``STEADY_RTOL``), the filter runs filterpy's ``predict_steadystate`` / ``update_steadystate``
with that P and K: the same x to rounding, at about a third of the cost. Anything that would move P (a reset,
a rejected or missing measurement, another dt, an explicit variance, new noise settings) returns it to the
full equations, which then continue from the exact P the full filter would hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from filterpy.kalman import KalmanFilter

from .design import LinearModel, discretise, linearise
from .errors import ConfigError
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
        for name in ("q_alt", "q_climb", "r_alt", "gate_nis", "reset_after_s", "init_var_alt_m2", "init_var_climb_m2s2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"KfConfig.{name} must be a positive finite number, got {v!r}")


class Estimate(NamedTuple):
    """The filter's output at one instant. ``valid`` is false until the filter has fused a measurement.

    Per-tick records are NamedTuples: immutable like a frozen dataclass, built in a fifth of the time."""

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


STEADY_RTOL = 1e-14  # P counts as converged when an update changes it by less than this, relative


class _Steady(NamedTuple):
    """The converged covariance and gain for one set of discrete matrices."""

    mats: tuple
    P_prior: np.ndarray
    P_post: np.ndarray
    K: np.ndarray


def _inv_1x1(s: np.ndarray) -> np.ndarray:
    """S⁻¹ of a 1×1 innovation covariance: 1/S, the same double numpy.linalg.inv returns, ~9 µs cheaper."""
    return 1.0 / s


class AltitudeKF:
    """Linear Kalman filter on the hover-linearised model (paper eq. 4–6)."""

    def __init__(self, model: VehicleModel, config: KfConfig | None = None) -> None:
        self.model = model
        self.config = config or KfConfig()
        self.lin: LinearModel = linearise(model)
        self._kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        self._kf.inv = _inv_1x1  # filterpy's documented hook for S⁻¹; S is 1×1 here
        self._kf.H = self.lin.C.copy()
        self._dt_cache: dict[float, tuple] = {}
        self._mats_dt: float | None = None  # the dt of the last matrices asked for, and them
        self._mats: tuple | None = None
        self.rejected_count = 0
        self._rejected_for_s = 0.0
        self._last_dt_s = 0.01
        self.fused_count = 0
        self._est_cache: tuple | None = None
        self._steady: _Steady | None = None  # the converged P and K, while they apply
        self._last_post: tuple | None = None  # (matrices, P after the last full update) for the convergence test
        self.reset(0.0)

    # -- configuration -------------------------------------------------------------------------------
    def set_config(self, config: KfConfig) -> None:
        """Apply new noise settings (live tuning); the state and covariance are kept."""
        self.config = config
        self._dt_cache.clear()
        self._mats_dt = None
        self._leave_steady()

    def _matrices(self, dt_s: float):
        if dt_s == self._mats_dt:  # the same dt as last time: every tick at a fixed rate
            return self._mats
        key = round(dt_s, 9)
        mats = self._dt_cache.get(key)
        if mats is None:
            q_c = np.diag([self.config.q_alt, self.config.q_climb])
            mats = discretise(self.lin, q_c, self.config.r_alt, dt_s)
            if len(self._dt_cache) > 64:
                self._dt_cache.clear()
            self._dt_cache[key] = mats
        self._mats_dt, self._mats = dt_s, mats
        return mats

    # -- state ---------------------------------------------------------------------------------------
    def reset(self, alt_m: float, climb_mps: float = 0.0) -> None:
        """Restart at a known state with the initial covariance; the fused count restarts too."""
        self._kf.x = np.array([[float(alt_m)], [float(climb_mps)]])
        self._kf.P = np.diag([self.config.init_var_alt_m2, self.config.init_var_climb_m2s2])
        self._rejected_for_s = 0.0
        self.fused_count = 0
        self._leave_steady()

    def _leave_steady(self) -> None:
        self._steady = None
        self._last_post = None

    @property
    def steady(self) -> bool:
        """True while the filter runs on its converged covariance."""
        return self._steady is not None

    @property
    def estimate(self) -> Estimate:
        # Asked for several times a tick (core, telemetry, log): rebuilt only when filterpy has replaced x or P
        # (it assigns new arrays, never writes in place) or the fused count changed validity.
        x, p, valid = self._kf.x, self._kf.P, self.fused_count > 0
        c = self._est_cache
        if c is not None and c[0] is x and c[1] is p and c[2].valid == valid:
            return c[2]
        est = Estimate(float(x[0, 0]), float(x[1, 0]), float(p[0, 0]), float(p[1, 1]), valid)
        self._est_cache = (x, p, est)
        return est

    @property
    def P(self) -> np.ndarray:
        return self._kf.P.copy()

    def equivalent_input(self, u: float) -> float:
        """δu for the linear model that gives the same acceleration as the thrust k_u·u² (eq. 12).

        The paper's filter uses δu = u − u_eq; this maps u through the exact thrust so the linear filter
        stays right far from hover (e.g. u = 0 is −g, not −2g). At u = u_eq both agree to first order.
        """
        return (self.model.thrust_n(u) - self.model.weight_n) / (2.0 * self.model.thrust_coeff_n * self.lin.u_eq)

    def predict(self, dt_s: float, u: float) -> None:
        """Propagate through F(dt), B_d(dt), Q_d(dt) with the commanded motor input ``u``."""
        mats = self._matrices(dt_s)
        kf = self._kf
        if self._last_post is not None and kf.P is not self._last_post[1]:
            self._last_post = None  # P moved since that update without another one: no test across the gap
        self._last_dt_s = dt_s
        kf.F, kf.B, kf.Q = mats[0], mats[1], mats[2]
        u_arr = np.array([[self.equivalent_input(u)]])
        ss = self._steady
        if ss is not None and ss.mats is mats and kf.P is ss.P_post:
            # The last tick ended with an update on the converged covariance: stay on the steady path.
            kf.predict_steadystate(u=u_arr)
            kf.P = ss.P_prior  # filterpy keeps P as it was; the prior is what the full predict would give
            return
        if ss is not None:
            self._leave_steady()  # another dt, or P grew (a tick without an update)
        kf.predict(u=u_arr)

    def fuse_baro(self, alt_m: float, var_m2: float | None = None) -> EstimatorStatus:
        """Fuse one barometric altitude. ``var_m2`` defaults to the design's r_alt / dt.

        Non-finite measurements are refused (counted as rejected). An innovation whose normalised square
        exceeds ``gate_nis`` is rejected; after ``reset_after_s`` of continuous rejection the filter resets to
        the measurement.
        """
        kf = self._kf
        R = self._matrices(self._last_dt_s)[3] if var_m2 is None else np.array([[float(var_m2)]])
        if not math.isfinite(alt_m):
            self._leave_steady()  # P is not updated this tick
            self.rejected_count += 1
            return EstimatorStatus(math.nan, math.nan, math.inf, False, self.rejected_count)
        y = alt_m - float(kf.x[0, 0])
        s = float(kf.P[0, 0] + R[0, 0])
        ratio = (y * y / s) / self.config.gate_nis
        if ratio > 1.0:
            self._leave_steady()  # P is not updated this tick
            self.rejected_count += 1
            self._rejected_for_s += self._last_dt_s
            if self._rejected_for_s >= self.config.reset_after_s:
                self.reset(alt_m, float(kf.x[1, 0]))
                self.fused_count = 1
                return EstimatorStatus(y, s, ratio, False, self.rejected_count, reset=True)
            return EstimatorStatus(y, s, ratio, False, self.rejected_count)
        ss = self._steady
        if ss is not None and kf.P is ss.P_prior and var_m2 is None:  # predicted on the steady path
            kf.update_steadystate(np.array([[alt_m]]))  # x += K·y with the converged K
            kf.P = ss.P_post
        else:
            if ss is not None:
                self._leave_steady()
            kf.update(np.array([[alt_m]]), R=R)
            self._check_converged(R if var_m2 is None else None)
        self._rejected_for_s = 0.0
        self.fused_count += 1
        return EstimatorStatus(y, s, ratio, True, self.rejected_count)

    def _check_converged(self, R_default: np.ndarray | None) -> None:
        """After a full update with the design's R: switch to the steady path when P stopped moving."""
        kf = self._kf
        mats = self._matrices(self._last_dt_s)
        if R_default is None or R_default is not mats[3]:
            self._last_post = None
            return
        last = self._last_post
        P = kf.P
        if last is not None and last[0] is mats and abs(P - last[1]).max() <= STEADY_RTOL * abs(P).max():
            self._steady = _Steady(mats, kf.P_prior, P, kf.K)
            self._last_post = None
            return
        self._last_post = (mats, P)

    def steady_state_gain(self, dt_s: float) -> np.ndarray:
        """The discrete steady-state Kalman gain (2, 1) for this dt (from the discrete Riccati equation)."""
        import scipy.linalg

        F, _, Q_d, R_d = self._matrices(dt_s)
        H = self.lin.C
        P = scipy.linalg.solve_discrete_are(F.T, H.T, Q_d, R_d)
        return P @ H.T @ np.linalg.inv(H @ P @ H.T + R_d)
