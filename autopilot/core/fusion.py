"""Three-state altitude filter: x = [alt_m, climb_mps, baro_bias_m], fusing barometer, GPS altitude and rangefinder.

The paper's two-state filter (:mod:`.estimator`) trusts one barometer; a real one drifts with the weather and the
temperature. As PX4's ekf2 and ArduPilot's EKF3 do, the barometer's offset becomes a state: the barometer measures
``alt + bias`` (H = [1, 0, 1]), and the GPS altitude and the downward rangefinder (flat ground at home) measure
``alt`` (H = [1, 0, 0]), which makes the bias observable. The bias is a random walk of intensity ``q_bias``
(m²/s); altitude and climb rate keep the paper's model and noise.

GPS altitude arrives late (a receiver's latency, PX4's ``EKF2_GPS_DELAY``): each prediction appends the altitude
to a short history, and a delayed measurement's innovation is taken against the altitude of ``delay_ticks`` ago,
corrected by every correction applied since; the gain and the update use the current covariance (the
measurement-shift approach: the state moved since, its uncertainty hardly). Without a delay it is the plain
update.

The equations are filterpy's ``KalmanFilter.predict`` / ``update`` written out for three states and one
scalar measurement at a time, in Python floats (the update in Joseph form expanded for a scalar measurement:
P − K·vᵀ − v·Kᵀ + s·K·Kᵀ with v = P·Hᵀ, s = H·P·Hᵀ + r). tests/unit/test_fusion.py holds them to filterpy's
numbers tick by tick.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

from .errors import ConfigError
from .estimator import AltitudeKF, EstimatorStatus, KfConfig
from .model import VehicleModel

HISTORY_TICKS_MAX = 200  # the longest GPS delay handled, in ticks (2 s at 100 Hz)


def history(hist: deque[float] | None, ticks: int) -> deque[float] | None:
    """The history a filter keeps for measurements ``ticks`` late (None: none): ``hist`` itself while its length
    fits, else a new one (at most HISTORY_TICKS_MAX)."""
    ticks = min(max(int(ticks), 0), HISTORY_TICKS_MAX)
    if ticks == 0:
        return None
    if hist is None or hist.maxlen != ticks + 1:
        return deque(maxlen=ticks + 1)
    return hist


class HeightGate(NamedTuple):
    """One aiding source's measurement noise (variance, m²) and gate (on innovation² / S)."""

    var_m2: float
    gate_nis: float


class SourceStatus(NamedTuple):
    """One aiding source: switched on, healthy (being fused), samples fused and rejected, the last innovation (m),
    its variance (m²) and test ratio (innovation²/S ÷ gate; > 1 rejected)."""

    on: bool
    healthy: bool
    fused: int
    rejected: int
    innovation_m: float
    innovation_var_m2: float
    test_ratio: float


class FusionStatus(NamedTuple):
    """What the telemetry reports of the fusion (ESTIMATOR_STATUS, EKF_STATUS_REPORT, DISTANCE_SENSOR): the baro
    bias (m) and its variance (m², NaN without fusion), the barometer's last test ratio, each source, and the last
    rangefinder report: whether one came, its distance (m, NaN out of range) and the sensor's range (m)."""

    bias_m: float
    var_bias_m2: float
    baro_test_ratio: float
    gps: SourceStatus
    rng: SourceStatus
    rng_heard: bool
    rng_m: float
    rng_min_m: float
    rng_max_m: float


class AltitudeKF3(AltitudeKF):
    """The bias-augmented filter. ``predict``, ``fuse_baro`` as the two-state filter's; ``fuse_height`` for GPS
    altitude and the rangefinder; ``reset_height`` for a rangefinder coming into range."""

    def __init__(self, model: VehicleModel, config: KfConfig | None = None, q_bias: float = 1e-3,
                 init_var_bias_m2: float = 0.01) -> None:  # fmt: skip
        if not (math.isfinite(q_bias) and q_bias > 0.0 and math.isfinite(init_var_bias_m2) and init_var_bias_m2 > 0):
            raise ConfigError(f"AltitudeKF3: q_bias and init_var_bias_m2 must be > 0, got {q_bias}, {init_var_bias_m2}")
        self.q_bias = q_bias
        self.init_var_bias_m2 = init_var_bias_m2
        self._hist: deque[float] | None = None  # alt − corrections so far, one a prediction (see the module doc)
        self._corr_m = 0.0
        self.aided = False
        super().__init__(model, config)

    # -- state ---------------------------------------------------------------------------------------
    def reset(self, alt_m: float, climb_mps: float = 0.0, bias_m: float = 0.0) -> None:
        super().reset(alt_m, climb_mps)
        self.x2 = float(bias_m)
        self.p02 = self.p12 = 0.0
        self.p22 = self.init_var_bias_m2
        if self._hist is not None:
            self._hist.clear()
        self._corr_m = 0.0

    def keep_history(self, ticks: int) -> None:
        """Keep the last ``ticks`` predicted altitudes (0: none) for delayed measurements."""
        self._hist = history(self._hist, ticks)

    @property
    def bias_m(self) -> float:
        return self.x2

    @property
    def var_bias_m2(self) -> float:
        return self.p22

    @property
    def P(self) -> np.ndarray:
        return np.array(
            [[self.p00, self.p01, self.p02], [self.p01, self.p11, self.p12], [self.p02, self.p12, self.p22]]
        )

    @property
    def x(self) -> np.ndarray:
        return np.array([self.x0, self.x1, self.x2])

    # -- propagation ---------------------------------------------------------------------------------
    def predict(self, dt_s: float, u: float, accel_mps2: float = 0.0) -> None:
        """x = F·x + B_d·δu, P = F·P·Fᵀ + Q_d, F = [[F2, 0], [0, 1]], Q_d = diag(Q2, q_bias·dt): the two-state
        filter's prediction of altitude and climb, then the bias column (F2 applied to it) and the bias variance."""
        super().predict(dt_s, u, accel_mps2)
        m = self._mats
        assert m is not None
        p02, p12 = self.p02, self.p12
        self.p02 = m.f00 * p02 + m.f01 * p12
        self.p12 = m.f10 * p02 + m.f11 * p12
        self.p22 += self.q_bias * dt_s
        if self._hist is not None:
            self._hist.append(self.x0 - self._corr_m)

    # -- fusion --------------------------------------------------------------------------------------
    def _update(self, y: float, v0: float, v1: float, v2: float, s: float) -> None:
        """The scalar update for innovation ``y`` with v = P·Hᵀ and s = H·P·Hᵀ + r."""
        k0, k1, k2 = v0 / s, v1 / s, v2 / s
        self.x0 += k0 * y
        self.x1 += k1 * y
        self.x2 += k2 * y
        # Joseph form for a scalar measurement: P − K·vᵀ − v·Kᵀ + s·K·Kᵀ.
        self.p00 += s * k0 * k0 - 2.0 * k0 * v0
        self.p01 += s * k0 * k1 - k0 * v1 - v0 * k1
        self.p02 += s * k0 * k2 - k0 * v2 - v0 * k2
        self.p11 += s * k1 * k1 - 2.0 * k1 * v1
        self.p12 += s * k1 * k2 - k1 * v2 - v1 * k2
        self.p22 += s * k2 * k2 - 2.0 * k2 * v2
        self._est = None
        self.fused_count += 1
        self._corr_m += k0 * y

    def fuse_baro(self, alt_m: float, var_m2: float | None = None) -> EstimatorStatus:
        """Fuse one barometric altitude (H = [1, 0, 1]); gate, counters and the reset after ``reset_after_s`` of
        rejections as the two-state filter's. The reset keeps the bias and moves the altitude to alt_m − bias; while
        ``aided`` (GPS or rangefinder healthy, set by the core) it keeps the altitude and resets the bias to
        alt_m − alt instead (ArduPilot's EKF3 likewise resets the baro offset, not the height, while it has GPS)."""
        r = self._matrices(self._last_dt_s).r if var_m2 is None else float(var_m2)
        if not math.isfinite(alt_m):
            self.rejected_count += 1
            return EstimatorStatus(math.nan, math.nan, math.inf, False, self.rejected_count)
        v0, v1, v2 = self.p00 + self.p02, self.p01 + self.p12, self.p02 + self.p22
        y = alt_m - self.x0 - self.x2
        s = v0 + v2 + r
        ratio = (y * y / s) / self.config.gate_nis
        if ratio > 1.0:
            self.rejected_count += 1
            self._rejected_for_s += self._last_dt_s
            if self._rejected_for_s >= self.config.reset_after_s:
                self._rejected_for_s = 0.0
                if self.aided:  # another source holds the altitude: the barometer's offset is what moved
                    self.x2 = alt_m - self.x0
                    self.p02, self.p12, self.p22 = 0.0, 0.0, self.init_var_bias_m2
                    self._est = None
                else:
                    self.reset(alt_m - self.x2, self.x1, self.x2)
                    self.fused_count = 1
                return EstimatorStatus(y, s, ratio, False, self.rejected_count, reset=True)
            return EstimatorStatus(y, s, ratio, False, self.rejected_count)
        self._update(y, v0, v1, v2, s)
        self._rejected_for_s = 0.0
        return EstimatorStatus(y, s, ratio, True, self.rejected_count)

    def fuse_height(self, z_m: float, gate: HeightGate, delay_ticks: int = 0, fuse: bool = True) -> EstimatorStatus:
        """Fuse a measurement of the altitude itself (GPS altitude above the origin, rangefinder distance):
        H = [1, 0, 0], variance ``gate.var_m2``, rejected when innovation²/S exceeds ``gate.gate_nis``. With
        ``delay_ticks`` the innovation is against the altitude that many predictions ago; ``fuse`` False only tests
        it. The status's ``rejected_count`` is the caller's to keep (each source counts its own)."""
        if not math.isfinite(z_m):
            return EstimatorStatus(math.nan, math.nan, math.inf, False, 0)
        then = self.x0
        hist = self._hist
        if delay_ticks > 0 and hist:
            then = hist[max(len(hist) - 1 - delay_ticks, 0)] + self._corr_m
        r = gate.var_m2
        v0, v1, v2 = self.p00, self.p01, self.p02
        y = z_m - then
        s = v0 + r
        ratio = (y * y / s) / gate.gate_nis
        if ratio > 1.0 or not fuse:
            return EstimatorStatus(y, s, ratio, False, 0)
        self._update(y, v0, v1, v2, s)
        return EstimatorStatus(y, s, ratio, True, 0)

    def reset_height(self, z_m: float, var_m2: float) -> float:
        """Set the altitude to a direct measurement of it (a rangefinder coming into range), moving the bias the
        other way so the barometer's prediction alt + bias is unchanged; the covariance follows (the new altitude
        has the measurement's variance, the bias inherits the old altitude's uncertainty). Returns the step (m)."""
        delta = z_m - self.x0
        v = self.p00 + 2.0 * self.p02 + self.p22  # var(alt + bias), kept
        c = self.p01 + self.p12  # cov(alt + bias, climb), kept
        self.x0 = z_m
        self.x2 -= delta
        self.p00, self.p01, self.p02 = var_m2, 0.0, -var_m2
        self.p12 = c
        self.p22 = v + var_m2
        self._corr_m += delta
        self._est = None
        return delta
