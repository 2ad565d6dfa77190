"""The hover throttle, learnt in flight (ArduCopter's ``MOT_HOVER_LEARN`` and ``MOT_THST_HOVER``), and the
controller's thrust-to-command mapping through it.

The controller asks for an acceleration ``a``; the model turns it into a command through T = m·(g + a) and
u = sqrt(T/k_u), so the hover command is u_hover = sqrt(m·g/k_u) and any error in m or k_u is an error in every
command. Here the hover throttle is the hover command as a fraction of the output range, h = u_hover / u_max with
u_max = sqrt(T_max/k_u): the model's is 1/sqrt(THR_MAX_G) (m and k_u cancel), 0.5774 with the defaults. With a
learnt hover command u_h = h·u_max the same demand maps as

    u = u_h·sqrt((g + a)/g),

which is the model's mapping when h is the model's. The controller keeps working in the model's newtons: it is
told ``ratio`` = h_model / h, clamps the thrust to T_max·ratio² (so u stays within u_max) and divides the model's
command by ``ratio``; the core multiplies the command by ``ratio`` before the estimator, the observer and the land
detector turn it into thrust, so each of them sees the thrust of the vehicle that flies.

How it learns is ArduCopter's (``Copter::update_throttle_hover``, ``AP_MotorsMulticopter::update_throttle_hover``):
a first-order filter of the throttle with ArduCopter's time constant, ``AP_MOTORS_THST_HOVER_TC`` (10 s), kept
within ``AP_MOTORS_THST_HOVER_MIN`` … ``_MAX`` (0.125 … 0.6875), on ticks when the vehicle is armed and not landed,
in a mode with automatic throttle, with no climb asked for (the reference's climb rate exactly zero) and a climb
rate under 0.6 m/s. ArduCopter also asks for a level attitude; this airframe is always level, so the measured
vertical acceleration (low-passed) must be small instead: the command is the hover command only in a steady hover.
PX4 estimates the same thing differently (``mc_hover_thrust_estimator``, used with ``MPC_USE_HTE``): a one-state
Kalman filter fusing the measured vertical acceleration against the thrust, a = g·(T/T_hover − 1), so it learns
during manoeuvres too; ArduCopter's filter needs nothing but the command and a steady hover. From PX4 comes one more
condition: it learns only once the vehicle has been above 1 m since it left the ground (PX4's "in air"), so a
takeoff that has not lifted off (TAKEOFF, the reference at its target, the vehicle still down) teaches nothing.

It learns, and its value is used, only while the estimator predicts from the accelerometer (``ALT_PRED_SRC`` 1 and
the IMU usable: :mod:`.imu_estimation`). With the paper's model predicting, the disturbance observer already covers a
wrong mass or k_u; learning too would count the error twice, and the paper's flights stay the paper's. The
acceleration it judges a steady hover by is the one the estimator's IMU monitor accepted last.

``MOT_HOVER_LEARN`` 2 saves the learnt value at disarm (ArduCopter's ``save_params_on_disarm``) through the parameter
table, which the shell persists as it does a PARAM_SET; 1 learns for this run only; 0 uses ``MOT_THST_HOVER`` as it
is. ``MOT_THST_HOVER`` 0 is the model's (it follows VEH_MASS, VEH_KU and THR_MAX_G); a value set or learnt is a
fraction of the output range those set and is kept when they change (it stays right when VEH_MASS follows a change of
the real mass). Setting it (0 for the model), or MOT_HOVER_LEARN, restarts from MOT_THST_HOVER.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

from .controller import Setpoint
from .estimator import Estimate
from .hotpath import clamp
from .model import VehicleModel
from .params import ParamSet

HOVER_TC_S = 10.0  # AP_MOTORS_THST_HOVER_TC
HOVER_MIN, HOVER_MAX = 0.125, 0.6875  # AP_MOTORS_THST_HOVER_MIN, _MAX
CLIMB_MAX_MPS = 0.6  # Copter::update_throttle_hover: |vel_d| < 0.6 m/s
AIRBORNE_M = 1.0  # PX4's hover thrust estimator learns once the vehicle has been this high (its "in air")
ACCEL_MAX_MPS2 = 1.0  # the measured vertical acceleration, low-passed, under this: a steady hover
ACCEL_TC_S = 0.2  # the low-pass's time constant (the accelerometer's noise and vibration are not motion)
# The mapping (and the observer) follow the learnt value in steps of this fraction (0.02 % of thrust), not every tick.
MAP_STEP = 1e-4
LEARN_OFF, LEARN, LEARN_AND_SAVE = 0, 1, 2  # MOT_HOVER_LEARN (ArduCopter's HoverLearn)


class ImuView(Protocol):
    """What it reads of the estimator's IMU (``Estimation.imu``, a
    :class:`~autopilot.core.imu_estimation.ImuPrediction`): whether the filter predicts from the accelerometer, and
    the vertical acceleration last accepted (m/s², up; NaN before one)."""

    on: bool

    @property
    def accel_up_mps2(self) -> float: ...


class HoverThrottle:
    """``update(...)`` once a tick while the estimator predicts from the IMU or the learnt value is in use,
    ``disarmed()`` at disarm. It tells the controller the ratio to map with through ``use_ratio`` (the position
    controller's ``use_hover``) and what to take over through ``shift`` (the estimation's ``disturbance_shift``), and
    re-reads MOT_* itself when the table changes. ``throttle`` is the hover throttle (fraction of u_max), ``active``
    whether it is in use (else the model's: ``ratio`` 1.0), ``learnt`` whether it has learnt since it was set or
    saved."""

    def __init__(self, params: ParamSet, use_ratio: Callable[[float], None], shift: Callable[[float], None]) -> None:
        self._params, self._use_ratio, self._shift = params, use_ratio, shift
        self._version = -1
        self._model: VehicleModel | None = None
        self._set_value = math.nan  # MOT_THST_HOVER as last read
        self._learn = -1  # MOT_HOVER_LEARN as last read
        self.active, self.learnt, self.ratio = False, False, 1.0
        self._mapped = 1.0  # the hover throttle the mapping was last given (ratio = model's / this)
        self.throttle = self._model_throttle = self._u_max = self._g = self._k_per_kg = 1.0
        self.accel_mps2 = 0.0  # the measured vertical acceleration (up), low-passed
        self._airborne = False  # above AIRBORNE_M since the vehicle was last on the ground
        self.configure(0.0)

    def configure(self, u: float) -> None:
        """Re-read MOT_* and the model. A new MOT_THST_HOVER (a user's, or the one saved at disarm), MOT_HOVER_LEARN
        or model starts from MOT_THST_HOVER (so MOT_HOVER_LEARN 0 uses it as it is)."""
        p = self._params
        self._version = p.version
        learn, value, model = int(p["MOT_HOVER_LEARN"]), p["MOT_THST_HOVER"], VehicleModel.from_params(p)
        if value == self._set_value and model == self._model and learn == self._learn:
            return
        self._set_value, self._model, self._learn = value, model, learn
        self._model_throttle = 1.0 / math.sqrt(model.thrust_max_g)  # u_hover / u_max of the model
        self._u_max, self._g = model.u_max, model.gravity_mps2
        self._k_per_kg = model.thrust_coeff_n / model.mass_kg
        self.throttle = self._model_throttle if value == 0.0 else clamp(value, HOVER_MIN, HOVER_MAX)
        self.learnt = False
        self._use(u)

    def _use(self, u: float) -> None:
        """Map with the hover throttle now in use. The thrust the core reports for the command ``u`` changes with it,
        k_u·(u·ratio)²: the disturbance observer is told, and takes the change over (no step in what is cancelled)."""
        old, self._mapped = self.ratio, self.throttle
        # x / x is exactly 1.0: the model's hover throttle maps exactly as the model does.
        ratio = self.ratio = self._model_throttle / self.throttle if self.active else 1.0
        self._use_ratio(ratio)
        if u and ratio != old:
            self._shift(self._k_per_kg * u * u * (old * old - ratio * ratio))

    def update(self, imu: ImuView, flying: bool, manual_throttle: bool, u: float, setpoint: Setpoint, est: Estimate,
               dt_s: float) -> None:  # fmt: skip
        """One tick while the estimator hears an IMU (or the learnt value is in use): the estimator's IMU, whether the
        vehicle is armed and not landed, whether the mode flies the pilot's throttle, the command ``u`` applied over
        the last interval and the ``setpoint`` it answered, the estimate."""
        # Every tick with an IMU runs this: members read more than once are bound to locals.
        if self._params.version != self._version:
            self.configure(u)
        accel = self.accel_mps2
        if (a := imu.accel_up_mps2) == a:  # NaN before the first good sample
            k = dt_s / ACCEL_TC_S
            accel = self.accel_mps2 = accel + (a - accel) * (k if k < 1.0 else 1.0)
        active = imu.on
        if active != self.active:
            self.active = active
            self._use(u)
        airborne = self._airborne = flying and (self._airborne or est.alt_m > AIRBORNE_M)
        if (
            active
            and airborne
            and self._learn
            and not manual_throttle
            and setpoint.climb_mps == 0.0  # ArduCopter's conditions for a hover at the hover throttle ...
            and u > 0.0
            and abs(est.climb_mps) < CLIMB_MAX_MPS
            and abs(accel) < ACCEL_MAX_MPS2  # ... and, for its level attitude, a small acceleration
        ):
            hover = self.throttle
            hover += dt_s / (dt_s + HOVER_TC_S) * (u / self._u_max - hover)
            hover = self.throttle = HOVER_MIN if hover < HOVER_MIN else HOVER_MAX if hover > HOVER_MAX else hover
            self.learnt = True
            step = hover - self._mapped
            if step > MAP_STEP * hover or -step > MAP_STEP * hover:
                self._use(u)

    def disarmed(self) -> None:
        """At disarm (ArduCopter's ``save_params_on_disarm``): MOT_HOVER_LEARN 2 saves what was learnt (once)."""
        if self.learnt and self._learn == LEARN_AND_SAVE:
            p = self._params
            p.save("MOT_THST_HOVER", self.throttle)
            self._set_value = p["MOT_THST_HOVER"]  # what it learnt is what the table holds: setting it again resets
            self.learnt = False  # saved: a flight that learns nothing saves nothing
