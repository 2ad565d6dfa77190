"""The land detector of a LANDING vehicle: its verdict ends the landing (the core disarms, as ArduCopter's LAND
does once ``land_complete`` is set).

Two rules; either one lands the vehicle.

**Touchdown** (the prompt one), in the stages of PX4's ``MulticopterLandDetector`` (ground contact, maybe landed,
landed) with ArduCopter's final test (``Copter::update_land_detector``: motors at their lower limit and the vehicle
not moving, for a while), on the Kalman filter's climb rate:

1. *descent established*: climb rate at or below −``DESCENT_FRAC``·LAND_SPEED for ``DESCENT_S``. The start of a
   descent passes through the same slow climb rates as a touchdown; this keeps it from looking like one.
2. *ground contact*: then the descent slows, climb rate above −``CONTACT_FRAC``·LAND_SPEED. After a touchdown
   the filter's model still predicts the descent and the barometer contradicts it on every sample, so its climb
   estimate rises steadily while it is smooth in a steady descent: a small rise is a clear sign.
3. *maybe landed*: contact held for ``MAYBE_S``; the landing then spools its thrust down to the armed idle over
   ``SPOOL_S`` (:attr:`LandDetector.spool`, 0 → 1). Contact is lost (and full control given back) when the climb
   rate falls below −``LOST_FRAC``·LAND_SPEED, which a vehicle in the air does as soon as its thrust is cut (the
   filter predicts with the thrust commanded).
4. *landed*: spooled down and still in contact for ``CONFIRM_S``. With its thrust near idle a vehicle in the air
   falls, so an updraft that slows the descent cannot get this far.

**Settled** (the rule before, kept as the backstop, e.g. for a landing started too close to the ground for a
descent to establish): ``|climb| < SETTLED_CLIMB_MPS`` and the thrust below ``SETTLED_THRUST`` of the weight, for
``SETTLED_S``. On its own it waits for the climb estimate to settle with the filter's slow pole (near 1/s) and then
for a whole ``SETTLED_S``.
"""

from __future__ import annotations

SETTLED_S = 1.0
SETTLED_CLIMB_MPS = 0.25
SETTLED_THRUST = 0.95  # fraction of the weight

DESCENT_FRAC = 0.9
DESCENT_S = 0.3
CONTACT_FRAC = 0.85
LOST_FRAC = 0.95
MAYBE_S = 0.15
SPOOL_S = 0.25
CONFIRM_S = 0.2


class LandDetector:
    """``update(...)`` once a tick while LANDING, True when landed; ``reset()`` when the flight state changes."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._descending_s = 0.0
        self.descent_seen = False
        self._contact_s = 0.0  # > 0 while in ground contact
        self.spool = 0.0  # how far the landing has spooled its thrust down to the armed idle (0 = not at all)
        self._settled_s = 0.0

    def update(self, dt_s: float, climb_mps: float, thrust_n: float, weight_n: float, land_speed_mps: float) -> bool:
        """One LANDING tick with the filter's climb rate (m/s, up) and the thrust commanded (N)."""
        if abs(climb_mps) < SETTLED_CLIMB_MPS and thrust_n < SETTLED_THRUST * weight_n:
            self._settled_s += dt_s
        else:
            self._settled_s = 0.0
        if self._settled_s >= SETTLED_S:
            return True
        if not self.descent_seen:
            self._descending_s = self._descending_s + dt_s if climb_mps <= -DESCENT_FRAC * land_speed_mps else 0.0
            self.descent_seen = self._descending_s >= DESCENT_S
            return False
        floor = (LOST_FRAC if self._contact_s > 0.0 else CONTACT_FRAC) * land_speed_mps
        if climb_mps <= -floor:
            self._contact_s = 0.0
            self.spool = 0.0
            return False
        self._contact_s += dt_s
        self.spool = min(max((self._contact_s - MAYBE_S) / SPOOL_S, 0.0), 1.0)
        return self._contact_s >= MAYBE_S + SPOOL_S + CONFIRM_S
