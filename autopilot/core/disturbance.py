"""Disturbance observer: the vertical acceleration the model does not explain (wind, a wrong mass or k_u), for the
controller to cancel and the filter to be told of.

The paper's PID leaves a steady or slow disturbance to its integrator, whose authority the paper profile keeps
small (ALT_KI × ALT_IMAX = 0.025 m/s²): a 1 m/s vertical wind pushes 0.2 m/s² through the drag. Worse, the
paper's filter is blind to it: a constant unmodelled acceleration d biases its altitude by d/(L2 + β·L1) and its
climb rate by L1 times that, about 1.2 s·d, and the D term pushes on that bias, so the hold gives way by about
2.5·d/Kp. Stiffer gains would hold it but change the step response the paper specifies. A disturbance observer
adds the rejection without touching that response (a two-degree-of-freedom design): with the model exact and no
disturbance its estimate stays at zero and the loop is the paper's.

It is a third-order Luenberger observer of the paper's model extended with a constant acceleration d,

    h' = v,   v' = T/m − g − β·v + d,   d' = 0,   β = B/m,

driven by the thrust that was applied (a saturated or spooled-down command is what it predicts with) and
corrected by each barometer sample the Kalman filter accepted, r = z_baro − h:

    h += Δ·l1·r,   v += Δ·l2·r,   d += Δ·l3·r   (Δ: the time since the last sample).

Its error poles are the third-order Butterworth pattern of radius ω (``ALT_DOB_W``), −ω and ω·e^{±j2π/3}:
det(sI − A + L·C) = s³ + (β + l1)s² + (β·l1 + l2)s + l3 = (s + ω)(s² + ω·s + ω²) gives l1 = 2ω − β,
l2 = 2ω² − β·l1, l3 = ω³. It is the pattern of the steady-state Kalman filter of this model with a random-walk
disturbance and white barometer noise (ω⁶ = the ratio of their intensities): for the same rejection it passes
less noise than a triple pole (the measured comparison: docs/paper.md, "Beyond the paper"). At rest the
estimate equals the disturbance exactly. It is clamped to ±``limit_mps2`` (``ALT_DOB_MAX``): whatever it believes,
it moves the thrust by no more.

What it learns from:
- The barometer, not the filter's estimate. The filter is told d̂ (``AltitudeKF.predict``'s ``accel_mps2``), so
  reading its output back would close a loop with no measurement in it whenever the filter leans on a slow
  source (GPS alone), and a GPS or rangefinder glitch in the estimate would read as an acceleration. The
  barometer's offset (its drift, the baro-bias state) moves slowly and has no second derivative to speak of.
- Not a step: a residual over ``JUMP_M`` and over ``JUMP_SIGMAS`` times the residuals' own RMS (kept over about
  a second: the barometer's noise, 0.05-0.3 m) is the barometer stepping (a re-zero), not motion. The observer
  re-anchors on it and keeps its estimate. (A fixed threshold takes a noisy barometer's larger samples for steps.)
- Not the ground: in the last ``LAND_HOLD_M`` of a landing, and whenever the core's ground-contact hint holds (the
  estimate within 5 cm of the ground with the thrust below the weight), it learns nothing and holds its mean: a
  mass error or a steady wind is still cancelled at touchdown. (Fading it there instead leaves the paper's loop to
  land a vehicle heavier than its model, which touches down hard.)
- Not a gap: with no barometer sample for ``ANCHOR_S`` the estimate fades to zero over ``FADE_S``, leaving the
  paper's loop.
- Not a stuck barometer: ``STALE_SAMPLES`` samples in a row exactly equal to the one before are stale (PX4's
  ``DataValidator`` counts repeats the same way), as good as none. A barometer that cannot move would tell it that
  every change of thrust is met by an equal disturbance, and it would cancel the controller's own commands.
- Whenever it stops learning it holds or fades ``mean_mps2``, its mean over the last second, not the last value,
  which carries the barometer's noise (a dead-reckoned descent from a moment of −0.18 m/s² landed 0.9 m early; a
  landing holding a moment of +0.23 m/s² touched down at 0.33 m/s).

The prediction holds the acceleration over the tick; the correction is Euler's (ω·dt = 0.04 at the defaults).
"""

from __future__ import annotations

import math

from .errors import ConfigError
from .hotpath import clamp
from .model import VehicleModel

JUMP_M = 0.5  # a residual this large, and JUMP_SIGMAS times the residuals' RMS, is the barometer stepping
JUMP_SIGMAS = 6.0
JUMP2_M2, JUMP_SIGMAS2 = JUMP_M * JUMP_M, JUMP_SIGMAS * JUMP_SIGMAS
ANCHOR_S = 0.1  # without a barometer sample for this long the observer stops learning
FADE_S = 1.0  # and its estimate fades to zero with this time constant
LAND_HOLD_M = 1.0  # landing below this estimated height it learns nothing and holds its mean (the ground is none)
STALE_SAMPLES = 10  # this many barometer samples equal to the one before: stuck (PX4's DataValidator counts them too)
MEAN_S = 1.0  # the time constant of the mean it fades from when it stops learning


class DisturbanceObserver:
    """``update(baro_alt_m, thrust_n, dt_s)`` once a tick in flight, with the thrust applied over the last interval
    and the barometric altitude the filter accepted this tick (NaN if none); ``hold`` instead near the ground;
    ``reset()`` on the ground. ``d_mps2`` is the clamped estimate (positive pushes up), ``mean_mps2`` its mean
    over the last ``MEAN_S``."""

    def __init__(self, model: VehicleModel, bandwidth_rps: float, limit_mps2: float) -> None:
        self.configure(model, bandwidth_rps, limit_mps2)
        self.reset()

    def configure(self, model: VehicleModel, bandwidth_rps: float, limit_mps2: float) -> None:
        if not (math.isfinite(bandwidth_rps) and bandwidth_rps > 0.0):
            raise ConfigError(f"DisturbanceObserver: bandwidth must be > 0 rad/s, got {bandwidth_rps!r}")
        if not (math.isfinite(limit_mps2) and limit_mps2 >= 0.0):
            raise ConfigError(f"DisturbanceObserver: limit must be >= 0 m/s^2, got {limit_mps2!r}")
        self.model = model
        self.bandwidth_rps = w = bandwidth_rps
        self.limit_mps2 = limit_mps2
        self._beta = beta = model.drag_nspm / model.mass_kg
        l1 = 2.0 * w - beta  # (s + w)(s^2 + w s + w^2) = s^3 + 2w s^2 + 2w^2 s + w^3
        self.gains = (l1, 2.0 * w * w - beta * l1, w * w * w)
        self._inv_mass = 1.0 / model.mass_kg
        self._g = model.gravity_mps2

    def reset(self) -> None:
        """Forget: the estimate is zero and the next barometer sample anchors the altitude."""
        self.alt_m, self.climb_mps, self.d_mps2, self.mean_mps2 = math.nan, 0.0, 0.0, 0.0
        self._since_s = 0.0  # since the last barometer sample
        self._last_z = math.nan
        self._repeats = 0  # barometer samples equal to the one before
        self._r2 = self._jump2 = 0.0  # the mean square of the residuals, over about MEAN_S, and JUMP_SIGMAS² of it
        self._learning = True

    def resume(self, d_mps2: float, climb_mps: float) -> None:
        """Take over from a measured disturbance (the IMU filter's, see .imu_estimation): forget, but start from
        ``d_mps2`` and the filter's ``climb_mps``; the next barometer sample anchors the altitude."""
        self.reset()
        self.d_mps2 = self.mean_mps2 = clamp(d_mps2, -self.limit_mps2, self.limit_mps2)
        self.climb_mps = climb_mps

    def _stop_learning(self, dt_s: float, fade: bool = True) -> float:
        """Not learning: from the mean (not a moment of noise), held or fading to zero."""
        if self._learning:
            self._learning = False
            self.d_mps2 = self.mean_mps2
        if fade:
            self.d_mps2 -= self.d_mps2 * min(dt_s / FADE_S, 1.0)
            self.mean_mps2 = self.d_mps2
        return self.d_mps2

    def shift(self, delta_mps2: float) -> None:
        """The model it is told the thrust by now explains ``delta_mps2`` less (a learnt hover throttle, see .hover):
        the estimate takes it over at once, so the model and the estimate together predict as before."""
        lim, d = self.limit_mps2, self.d_mps2 + delta_mps2
        self.d_mps2 = d if -lim <= d <= lim else (lim if d > lim else -lim)  # clamp, written out (every learning tick)
        self.mean_mps2 += delta_mps2

    def hold(self, climb_mps: float) -> float:
        """A tick it must not learn from (near the ground, which may be holding the vehicle): the estimate is held at
        its mean, and the next sample anchors the altitude again, with the filter's ``climb_mps``."""
        self.alt_m, self.climb_mps = math.nan, climb_mps
        return self._stop_learning(0.0, fade=False)

    def update(self, baro_alt_m: float, thrust_n: float, dt_s: float) -> float:
        """Advance one interval with the applied thrust, then correct with the sample if there is one; returns the
        clamped estimate (m/s²). Every tick in flight runs it: members read twice are bound to locals."""
        v, d = self.climb_mps, self.d_mps2
        accel = thrust_n * self._inv_mass - self._g - self._beta * v + d
        h = self.alt_m + dt_s * (v + 0.5 * dt_s * accel)
        v += dt_s * accel
        since = self._since_s + dt_s
        if baro_alt_m != baro_alt_m:  # NaN: no sample this tick
            self.alt_m, self.climb_mps, self._since_s = h, v, since
            return self._stop_learning(dt_s) if since > ANCHOR_S else d
        self._since_s = 0.0
        if baro_alt_m == self._last_z:
            self._repeats += 1
            if self._repeats >= STALE_SAMPLES:  # stuck: as good as no barometer
                self.alt_m, self.climb_mps = baro_alt_m, v
                return self._stop_learning(dt_s)
        else:
            self._repeats = 0
            self._last_z = baro_alt_m
        r = baro_alt_m - h
        r2 = r * r
        if (r2 > self._jump2 and r2 > JUMP2_M2) or r != r or not self._learning:
            # The first sample (alt_m NaN), a step in the barometer, or back after a pause or a gap: anchor again,
            # keep what is left of the estimate.
            self.alt_m, self.climb_mps = baro_alt_m, v
            self._learning = True
            return d
        k = since / MEAN_S if since < MEAN_S else 1.0
        mean_r2 = self._r2 = self._r2 + (r2 - self._r2) * k
        self._jump2 = JUMP_SIGMAS2 * mean_r2
        l1, l2, l3 = self.gains
        self.alt_m = h + since * l1 * r
        self.climb_mps = v + since * l2 * r
        d += since * l3 * r
        lim = self.limit_mps2
        d = self.d_mps2 = clamp(d, -lim, lim)
        self.mean_mps2 += (d - self.mean_mps2) * k
        return d
