"""The altitude target, its shaped reference and the PID controller: the part the flight modes steer (ArduCopter's
``AC_PosControl`` on the vertical axis: modes set targets and limits, the vehicle runs the controller each tick).

The modes and the mission runner call its methods (set a target, stop under limits, restart the path at the
estimate); the core calls :meth:`PosControl.fly` each tick in the air for the setpoint and the motor command.
"""

from __future__ import annotations

import math

from .controller import AltitudeController, ControlTerms, PidGains, Setpoint
from .estimator import Estimate
from .hotpath import new_record
from .model import VehicleModel
from .params import ParamSet
from .reference import ReferenceGenerator, ReferenceLimits, stopping_point

MIN_HOLD_ALT_M = 0.5  # a hold below this is raised to it (as ALT_HOLD and GUIDED do)
GROUND_SETPOINT = Setpoint(0.0)  # the setpoint reported while the motors are off or idle


class PosControl:
    """``target_alt_m`` is the altitude asked for (above home); the reference shapes the path to it."""

    def __init__(self, model: VehicleModel, params: ParamSet) -> None:
        self.reference = ReferenceGenerator()
        self.controller = AltitudeController(model, _gains(params))
        self.target_alt_m = 0.0
        # The pilot's climb rate (m/s) and its acceleration limit while a stick flies the path, else None.
        self.climb_rate_mps: float | None = None
        self._rate_accel_mps2 = 0.0
        self.configure(model, params)

    def configure(self, model: VehicleModel, p: ParamSet) -> None:
        """Gains, limits and the armed idle from the table (live tuning: the state is kept)."""
        self._model = model
        self.limits = ReferenceLimits(p["ALT_CLIMB_MAX"], p["ALT_SINK_MAX"], p["ALT_ACC_MAX"])
        # MOT_SPIN_ARM as ArduCopter's: a fraction of the whole output range (0 .. u_max).
        self.u_spin_arm = p["MOT_SPIN_ARM"] * model.u_max
        self.controller.model = model
        self.controller.set_gains(_gains(p))
        self.reference.limits = self.limits
        self.reference.enabled = bool(p["ALT_REF_ENABLE"])

    # -- what the modes ask ----------------------------------------------------------------------------
    def target(self) -> float:
        return self.target_alt_m

    def set_target(self, alt_m: float) -> None:
        self.target_alt_m = float(alt_m)
        self.climb_rate_mps = None
        self.reference.set_target(self.target_alt_m)

    def set_climb_rate(self, climb_mps: float, accel_max_mps2: float) -> None:
        """Fly the path at ``climb_mps`` from now on (the pilot's stick in ALT_HOLD and LOITER), reached within
        ``accel_max_mps2``; a target set later ends it."""
        self.climb_rate_mps = climb_mps
        self._rate_accel_mps2 = accel_max_mps2

    def end_climb_rate(self) -> None:
        """The stick's mode ends: hold where the path stops (at least MIN_HOLD_ALT_M)."""
        if self.climb_rate_mps is not None:
            ref = self.reference  # stopped under the limits its path follows from now on (no jump in the demand)
            self.set_target(max(stopping_point(ref.alt_m, ref.climb_mps, ref.limits), MIN_HOLD_ALT_M))

    def stopping_alt_m(self) -> float:
        """Where the path would stop now under the pilot's acceleration (while a stick flies it)."""
        ref = self.reference
        return ref.alt_m + ref.climb_mps * abs(ref.climb_mps) / (2.0 * max(self._rate_accel_mps2, 1e-3))

    def restart(self, alt_m: float, climb_mps: float = 0.0) -> None:
        """Start the path at the vehicle's state (no jump in the reference)."""
        self.reference.reset(alt_m, climb_mps)

    def resume(self, alt_m: float, to_target: bool) -> None:
        """Restart the path at rest at ``alt_m``, heading for the target (``to_target``) or staying there."""
        self.reference.reset(alt_m)
        self.climb_rate_mps = None
        self.reference.set_target(self.target_alt_m if to_target else alt_m)

    def shift(self, step_m: float) -> None:
        """The estimate stepped (a rangefinder reset): the setpoint moves with it, the target stays where it was."""
        self.reference.alt_m += step_m

    def follow(self, reset_to: tuple[float, float] | None, step_m: float) -> None:
        """The estimator restarted at ``reset_to`` (altitude, climb: the barometer back after its failsafe) or stepped
        by ``step_m`` (a rangefinder reset): the reference follows it, so the vehicle does not jump; the target stays
        where it was asked."""
        if reset_to is not None:
            self.restart(*reset_to)
        if step_m:
            self.shift(step_m)

    def default_limits(self) -> ReferenceLimits:
        """The path's limits from the parameters (ALT_CLIMB_MAX, ALT_SINK_MAX, ALT_ACC_MAX)."""
        return self.limits

    def use_limits(self, limits: ReferenceLimits | None) -> None:
        """The path's limits from now on (None: the parameters')."""
        self.reference.limits = limits or self.limits

    def stop(self, est: Estimate, limits: ReferenceLimits | None = None) -> None:
        """Brake to a stop under ``limits`` (None: the parameters') from the estimated state and hold where the
        path stops."""
        limits = limits or self.limits
        self.reference.limits = limits
        self.reference.reset(est.alt_m, est.climb_mps)
        self.set_target(max(stopping_point(est.alt_m, est.climb_mps, limits), MIN_HOLD_ALT_M))

    def hold(self, est: Estimate) -> None:
        """Hold the estimated altitude (at least MIN_HOLD_ALT_M), from the estimated state."""
        self.reference.reset(est.alt_m, est.climb_mps)
        self.set_target(max(est.alt_m, MIN_HOLD_ALT_M))

    def arrived(self, alt_m: float, tolerance_m: float) -> bool:
        """The reference and the estimate ``alt_m`` are both within ``tolerance_m`` of the target."""
        target = self.target_alt_m
        return abs(self.reference.alt_m - target) < tolerance_m and abs(alt_m - target) < tolerance_m

    def reset_controller(self) -> None:
        self.controller.reset()

    def use_hover(self, ratio: float) -> None:
        """The hover throttle in use, relative to the model's (see .hover; 1.0: the model's)."""
        self.controller.set_hover_ratio(ratio)

    # -- the tick --------------------------------------------------------------------------------------
    def fly(self, est: Estimate, dt_s: float, cancel_mps2: float, hold_integral: int, sink_mps: float | None,
            spool: float) -> tuple[Setpoint, float, ControlTerms]:  # fmt: skip
        """One tick in the air: the setpoint (the shaped path's, or with ``sink_mps`` a descent at that rate with
        no floor: a landing, which the land detector ends on the ground) and the motor command for it.
        ``cancel_mps2``: the disturbance to cancel; ``hold_integral`` non-zero: learn nothing (a dead-reckoned
        estimate); ``spool`` (0 … 1): how far a landing has spooled its thrust down to the armed idle."""
        rate, reference = self.climb_rate_mps, self.reference
        if sink_mps is None:
            if rate is None:
                setpoint = reference.update(dt_s)
            else:
                setpoint = reference.update_rate(rate, self._rate_accel_mps2, dt_s)
        else:
            reference.alt_m -= sink_mps * dt_s
            reference.target_alt_m = reference.alt_m
            setpoint = new_record(Setpoint, (reference.alt_m, -sink_mps, 0.0))
        controller = self.controller
        xi = controller.integral_ms
        u, terms = controller.update(est.alt_m, est.climb_mps, setpoint, dt_s, cancel_mps2)
        if hold_integral:
            controller.integral_ms = xi
        if spool:
            # Maybe landed: thrust spooled down towards the armed idle (land_detector.py, stage 3).
            model = self._model
            idle_n = model.thrust_n(self.u_spin_arm)  # the armed idle: the ON_GROUND command
            u = model.u_for_thrust((1.0 - spool) * model.thrust_n(u) + spool * idle_n)
        return setpoint, u, terms


def alt_refusal(alt_m: float, alt_max_m: float) -> str:
    """Why ``alt_m`` (above home) is not a target the vehicle accepts ("" when it is)."""
    if not math.isfinite(alt_m):
        return "altitude must be finite"
    if not (0.0 < alt_m <= alt_max_m):
        return f"altitude {alt_m:.1f} m outside (0, {alt_max_m:g}] m"
    return ""


def _gains(p: ParamSet) -> PidGains:
    return PidGains(p["ALT_KP"], p["ALT_KI"], p["ALT_KD"], -p["ALT_IMAX"], p["ALT_IMAX"])
