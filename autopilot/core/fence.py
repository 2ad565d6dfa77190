"""The altitude fence: ArduPilot's ``AC_Fence`` (libraries/AC_Fence/AC_Fence.cpp), its altitude part, and
ArduCopter's response to a breach (ArduCopter/fence.cpp), with ArduCopter's parameters, meanings and defaults.

- ``FENCE_ENABLE`` 1 turns on the fences ``FENCE_TYPE`` configures (a bitmask: 1 max altitude, 2 circle, 4
  polygon, 8 min altitude). This vehicle is always over home, so the circle (centred on home) is never left and no
  polygon is ever loaded (the fence mission is answered empty): only bits 1 and 8 can breach.
- The ceiling (bit 1) is breached at ``FENCE_ALT_MAX`` (m above home) and at or above it; the floor (bit 8) at
  ``FENCE_ALT_MIN`` and below, and only once the vehicle has been ``FENCE_MARGIN`` above it ("Min Alt fence
  enabled (auto enable)"); it is off again while landing or landed, as AC_Fence's auto-disable does.
- A breach is new once; a vehicle that goes on 20 m past it (AC_FENCE_ALT_MAX_BACKUP_DISTANCE) breaches again.
  Back inside, it is cleared ("Fence breach cleared").
- Armed, a new breach is announced ("Max Alt fence breached") and ``FENCE_ACTION`` (ArduCopter's values) chooses
  the mode (:data:`ACTION_MODES`; the core lands if that mode is refused, ArduCopter's "or Land"); more than 100 m
  outside (AC_FENCE_GIVE_UP_DISTANCE), LAND; on the ground, a disarm. 0 reports only.
- Commands: a GUIDED target or takeoff altitude outside an enabled fence is refused (ArduCopter's
  ``check_destination_within_fence``, which ``ModeGuided::set_destination`` asks); mission items above the ceiling
  are refused at upload (:func:`item_check`; ArduCopter itself takes them and breaches in flight). RTL returns no
  higher than ``FENCE_ALT_MAX - FENCE_MARGIN`` (:func:`safe_ceiling_m`, as ArduCopter's ``mode_rtl.cpp``).

A part: it owns the breach state and returns what the vehicle must do (a :class:`~.failsafes.FailsafeAction`);
the core carries it out. ArduCopter checks at 25 Hz; here every tick, as a check is a few comparisons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .events import Events
from .failsafes import DISARM, NONE, FailsafeAction
from .mission import ACCEPTED, ALT_CMDS, AMSL_FRAMES, RELATIVE_FRAMES, Check, MissionItem, Result
from .params import ParamSet
from .records import FS_FENCE, FlightState, Mode, Severity

ALT_MAX, CIRCLE, POLYGON, ALT_MIN = 1, 2, 4, 8  # FENCE_TYPE bits (AC_FENCE_TYPE_*)
PRESENT = ALT_MAX | CIRCLE | ALT_MIN  # AC_Fence::present(): the polygon only with points loaded (never here)
BACKUP_M = 20.0  # AC_FENCE_ALT_MAX_BACKUP_DISTANCE, AC_FENCE_ALT_MIN_BACKUP_DISTANCE
GIVE_UP_M = 100.0  # AC_FENCE_GIVE_UP_DISTANCE: farther outside than this, LAND whatever FENCE_ACTION says
NAMES = ((ALT_MAX, "Max Alt"), (CIRCLE, "Circle"), (POLYGON, "Polygon"), (ALT_MIN, "Min Alt"))
REPORT_ONLY = 0
# FENCE_ACTION (ArduCopter's values) -> the mode flown, LAND if it is refused: 1 RTL or Land, 2 Always Land,
# 3 SmartRTL or RTL or Land, 4 Brake or Land, 5 SmartRTL or Land (no SmartRTL here: the next choice).
ACTION_MODES = {1: Mode.RTL, 2: Mode.LAND, 3: Mode.RTL, 4: Mode.BRAKE, 5: Mode.LAND}


@dataclass(frozen=True)
class FenceConfig:
    """The FENCE_* parameters (m above home)."""

    enable: bool
    types: int
    alt_max_m: float
    alt_min_m: float
    margin_m: float
    action: int

    @classmethod
    def from_params(cls, p: ParamSet) -> FenceConfig:
        return cls(bool(p["FENCE_ENABLE"]), int(p["FENCE_TYPE"]), p["FENCE_ALT_MAX"], p["FENCE_ALT_MIN"],
                   p["FENCE_MARGIN"], int(p["FENCE_ACTION"]))  # fmt: skip

    @property
    def ceiling_m(self) -> float:
        """The enabled ceiling (inf when there is none)."""
        return self.alt_max_m if self.enable and self.types & ALT_MAX else math.inf


def names(fences: int) -> str:
    """AC_Fence::get_fence_names: "Max Alt fence", "Max Alt and Min Alt fences"."""
    found = [name for bit, name in NAMES if fences & bit]
    if not found:
        return ""
    joined = found[0] if len(found) == 1 else ", ".join(found[:-1]) + " and " + found[-1]
    return joined + (" fences" if len(found) > 1 else " fence")


def safe_ceiling_m(p: ParamSet) -> float:
    """The highest altitude RTL returns at: the enabled ceiling less FENCE_MARGIN (AC_Fence::get_safe_alt_max),
    inf with no ceiling."""
    cfg = FenceConfig.from_params(p)
    return cfg.ceiling_m - cfg.margin_m


def item_check(item: MissionItem, p: ParamSet, home_amsl_m: float) -> Check:
    """Whether mission item ``item``'s altitude is under the enabled ceiling (MAV_MISSION_INVALID_PARAM7, the
    result :func:`~.mission.check_item` gives an altitude out of range, if not). AMSL altitudes are converted with
    ``home_amsl_m``; before home is known (NaN) they are left to the fence in flight."""
    ceiling = FenceConfig.from_params(p).ceiling_m
    if item.seq == 0 or item.command not in ALT_CMDS or math.isinf(ceiling):
        return ACCEPTED
    rel = item.z if item.frame in RELATIVE_FRAMES else item.z - home_amsl_m if item.frame in AMSL_FRAMES else math.nan
    if rel > ceiling:
        return Check(Result.INVALID_PARAM7, f"item {item.seq}: altitude {rel:g} m above FENCE_ALT_MAX {ceiling:g} m")
    return ACCEPTED


class Fence:
    """The altitude fence. The core reads :attr:`enabled` (whether a tick must :meth:`check`) and :attr:`bits`
    (:data:`~.records.FS_FENCE` while a fence is breached, else 0: its part of ``CoreStatus.failsafes``)."""

    def __init__(self, events: Events, params: ParamSet) -> None:
        self._events = events
        self._params = params
        self._version = -1
        self.cfg = FenceConfig.from_params(params)
        self._on = 0  # the fences enabled now (AC_Fence's _enabled_fences): the floor only once reached
        self.breaches = 0  # the fences breached (FENCE_TYPE bits)
        self.bits = 0
        self.enabled = False
        self._backup_m = {ALT_MAX: math.inf, ALT_MIN: -math.inf}  # where a breach goes on far enough to be new
        self.configure()

    def configure(self) -> None:
        """Re-read the parameters (after a change). FENCE_ENABLE turns every configured fence on but the floor (it
        waits to be reached), or all off, their breaches cleared (AC_Fence::update)."""
        p = self._params
        self._version = p.version
        cfg = self.cfg = FenceConfig.from_params(p)
        self._on = (cfg.types & ~ALT_MIN) | (self._on & ALT_MIN & cfg.types) if cfg.enable else 0
        self._clear(~self._on)
        self.enabled = cfg.enable and bool(cfg.types & (ALT_MAX | ALT_MIN))

    def _fresh(self) -> FenceConfig:
        if self._params.version != self._version:  # a command between a parameter change and the next tick
            self.configure()
        return self.cfg

    def _clear(self, fences: int) -> None:
        self.breaches &= ~fences
        self.bits = FS_FENCE if self.breaches else 0
        if fences & ALT_MAX:
            self._backup_m[ALT_MAX] = math.inf
        if fences & ALT_MIN:
            self._backup_m[ALT_MIN] = -math.inf

    # -- the tick ------------------------------------------------------------------------------------------
    def check(self, alt_m: float, armed: bool, state: FlightState) -> FailsafeAction:
        """One check at altitude ``alt_m`` (m above home, the estimate): what a new breach asks for, if any."""
        if not math.isfinite(alt_m):
            return NONE
        landed = state == FlightState.ON_GROUND  # ArduCopter's land_complete
        before = self.breaches
        new = self._breached(alt_m, not armed or landed or state == FlightState.LANDING)
        if not new:
            if before and not self.breaches and not landed:
                self._events.add(Severity.NOTICE, "Fence breach cleared")
            return NONE
        if not armed:
            return NONE
        if not landed:
            self._events.add(Severity.NOTICE, names(new) + " breached")
        return self._response(new, alt_m, landed)

    def _breached(self, alt_m: float, landing: bool) -> int:
        """The new breaches (AC_Fence::check): the floor off while landing or landed, on once reached."""
        cfg = self.cfg
        if landing and self._on & ALT_MIN:
            self._on &= ~ALT_MIN
            self._clear(ALT_MIN)
            self._events.add(Severity.NOTICE, names(ALT_MIN) + " auto-disabled")
        new = self._crossed(ALT_MAX, alt_m >= cfg.alt_max_m, alt_m >= self._backup_m[ALT_MAX], alt_m + BACKUP_M)
        if self._on & ALT_MIN:
            new |= self._crossed(ALT_MIN, alt_m <= cfg.alt_min_m, alt_m <= self._backup_m[ALT_MIN], alt_m - BACKUP_M)
        elif not landing and cfg.types & ALT_MIN and cfg.enable and alt_m >= cfg.alt_min_m + cfg.margin_m:
            self._on |= ALT_MIN
            self._events.add(Severity.NOTICE, names(ALT_MIN) + " enabled (auto enable)")
        return new

    def _crossed(self, fence: int, outside: bool, past_backup: bool, backup_m: float) -> int:
        """``fence``'s new breach (``fence`` or 0): outside it for the first time, or past its backup."""
        if not self._on & fence:
            return 0
        if not outside:
            if self.breaches & fence:
                self._clear(fence)
            return 0
        if self.breaches & fence and not past_backup:
            return 0
        self.breaches |= fence
        self.bits = FS_FENCE
        self._backup_m[fence] = backup_m
        return fence

    def _response(self, new: int, alt_m: float, landed: bool) -> FailsafeAction:
        """ArduCopter's Copter::fence_check response to the new breaches ``new``."""
        cfg = self.cfg
        if cfg.action == REPORT_ONLY:
            return NONE
        if landed:
            return DISARM
        outside_m = max(alt_m - cfg.alt_max_m if new & ALT_MAX else -math.inf,
                        cfg.alt_min_m - alt_m if new & ALT_MIN else -math.inf)  # fmt: skip
        if outside_m > GIVE_UP_M:
            return FailsafeAction(Mode.LAND)
        return FailsafeAction(ACTION_MODES.get(cfg.action, Mode.RTL))

    # -- commands ------------------------------------------------------------------------------------------
    def target_refusal(self, alt_m: float) -> str:
        """Why an altitude target (m above home) is outside an enabled fence, "" when it is not
        (AC_Fence::check_destination_within_fence: above the ceiling; below the floor once the floor is on)."""
        cfg = self._fresh()
        if self._on & ALT_MAX and alt_m > cfg.alt_max_m:
            return f"altitude {alt_m:.1f} m above the fence (FENCE_ALT_MAX {cfg.alt_max_m:g} m)"
        if self._on & ALT_MIN and alt_m < cfg.alt_min_m:
            return f"altitude {alt_m:.1f} m below the fence (FENCE_ALT_MIN {cfg.alt_min_m:g} m)"
        return ""

    def prearm_failures(self) -> list[str]:
        """AC_Fence::pre_arm_check, its altitude part (nothing while FENCE_ENABLE is 0)."""
        cfg = self._fresh()
        if not cfg.enable:
            return []
        if not cfg.types & PRESENT:
            return ["Fences enabled, but none selected"]
        if self.breaches:
            return [f"Vehicle breaching {names(self.breaches)}"]
        if cfg.alt_max_m < cfg.alt_min_m:
            return ["FENCE_ALT_MAX < FENCE_ALT_MIN"]
        if cfg.alt_max_m - cfg.alt_min_m <= 2.0 * cfg.margin_m:
            return ["FENCE_MARGIN too big"]
        return []

    def sys_status(self) -> tuple[bool, bool]:
        """SYS_STATUS's geofence bit as AC_Fence's sys_status_present and sys_status_enabled give it: (present,
        enabled); a fence breached (``bits``) is one not healthy."""
        cfg = self._fresh()
        present = bool(cfg.types & PRESENT)
        return present, present and cfg.action != REPORT_ONLY and bool(self._on)
