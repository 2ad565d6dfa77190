"""AUTO: flying the stored mission, item by item (ArduCopter's ``mode_auto.cpp`` and ``AP_Mission`` on one axis).

A part of :class:`~autopilot.core.flight.FlightCore` (its mixin, like :mod:`.modes`). The rules:

- AUTO is entered by a mode change or MAV_CMD_MISSION_START. It needs a mission. Armed on the ground, the first
  NAV item to fly must be NAV_TAKEOFF (ArduCopter refuses with "Missing Takeoff Cmd"). Disarmed it may be
  selected, but not armed in (ArduCopter's AUTO does not allow arming): arm in GUIDED, then start the mission.
- Each altitude item sets the target; the shaped reference drives the change. An item is *reached* when the
  estimate is within ``WP_ALT_ACC`` of its altitude: MISSION_ITEM_REACHED goes out then, and the item's hold
  (NAV_WAYPOINT param1, NAV_LOITER_TIME param1) starts, timed on vehicle time. NAV_LOITER_UNLIM holds until the
  mode or the current item changes. CONDITION_DELAY and NAV_DELAY hold the altitude for their time. DO_JUMP
  repeats a span (param2 times, -1 forever); DO_CHANGE_SPEED sets the climb (type 2) or descent (type 3) speed
  for the rest of the mission (-2 back to the parameters; types 0 and 1 are horizontal, so ignored). NAV_LAND
  lands and disarms; NAV_RETURN_TO_LAUNCH flies RTL's climb, loiter and landing.
- After the last item the vehicle has landed (a LAND or RTL item) or it holds in LOITER. The mission is
  COMPLETE; entering AUTO again starts it over.
- A mode change (a ground station's or a failsafe's) pauses the mission; AUTO resumes it at the current item,
  which starts again.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

from .estimation import Estimation
from .estimator import Estimate
from .mission import (
    AMSL_FRAMES,
    DELAY_CMDS,
    MISSION_MODE_ACTIVE,
    MISSION_MODE_SUSPENDED,
    NAV_CMDS,
    SPEED_CLIMB,
    SPEED_DESCENT,
    Cmd,
    Mission,
    MissionItem,
    MissionState,
    MissionStatus,
)
from .params import ParamSet
from .records import CommandResult, FlightState, Mode, Severity
from .reference import ReferenceGenerator, ReferenceLimits

DO_CHAIN_MAX = 64  # DO items run in one tick before a NAV item; more is a loop of jumps with nothing to fly
HOLD_EPS_S = 1e-9  # a hold of n ticks ends on its n-th tick, whatever the sum of dt rounds to
LANDING_ITEMS = (Cmd.NAV_LAND, Cmd.NAV_RETURN_TO_LAUNCH)


class AutoMission:
    params: ParamSet
    reference: ReferenceGenerator
    ref_limits: ReferenceLimits
    mode: Mode

    state: FlightState
    armed: bool
    target_alt_m: float
    estimation: Estimation
    _rtl_phase: int
    _event: Callable[[Severity, str], None]
    _set_state: Callable[[FlightState], None]
    _set_target: Callable[[float], None]
    _start_landing: Callable[[], None]
    _rtl_start: Callable[[], None]
    _begin_takeoff: Callable[[float], None]
    set_mode: Callable[[int], CommandResult]

    def _init_mission(self) -> None:
        self.mission = Mission()
        self._seq = 0  # the current item (1..total), 0 with no mission
        self._last = 0  # the last item to fly (MISSION_START's last_item), 0 the mission's end
        self._mstate = MissionState.NO_MISSION
        self._auto_active = False  # the tick flies an item (AUTO, not paused)
        self._item: MissionItem | None = None
        self._item_alt_m = math.nan  # the item's altitude above home, NaN for items without one
        self._item_reached = False
        self._item_timer_s = 0.0
        self._hold_s = 0.0  # the item's hold once reached (inf: until the mode changes)
        self._jumps: dict[int, int] = {}  # DO_JUMP seq -> jumps done
        self._auto_limits: ReferenceLimits | None = None  # DO_CHANGE_SPEED's, for the rest of the mission
        self._reached: list[int] = []
        self.mission_status = MissionStatus(0, 0, MissionState.NO_MISSION, MISSION_MODE_SUSPENDED, 0)

    # -- the mission store -----------------------------------------------------------------------------
    def _publish(self) -> None:
        m = self.mission
        mode = MISSION_MODE_ACTIVE if self.mode == Mode.AUTO else MISSION_MODE_SUSPENDED
        st = MissionStatus(self._seq, m.total, self._mstate, mode, m.opaque_id)
        if st != self.mission_status:
            self.mission_status = st

    def set_mission(self, mission: Mission) -> CommandResult:
        """Replace the mission. In AUTO the current item (or the last one, if fewer) starts again."""
        self.mission = mission
        self._jumps.clear()
        if mission.total == 0:
            self._seq, self._mstate = 0, MissionState.NO_MISSION
            if self._auto_active:
                self._auto_active = False
                self._event(Severity.WARNING, "Mission cleared: LOITER")
                self.set_mode(Mode.LOITER)
        elif self._auto_active:
            self._seq = min(max(self._seq, 1), mission.total)
            self._start_item(self._seq)
        else:
            self._seq, self._mstate = 1, MissionState.NOT_STARTED
        self._last = 0
        self._publish()
        return CommandResult(True)

    def clear_mission(self) -> CommandResult:
        if self.mode == Mode.AUTO:
            return CommandResult(False, "Mission: cannot clear in AUTO")
        return self.set_mission(Mission())

    def set_mission_current(self, seq: int) -> CommandResult:
        """Make item ``seq`` current (MISSION_SET_CURRENT); in AUTO it is flown at once. Seq 0 means item 1, as
        home is not flown."""
        total = self.mission.total
        if total == 0:
            return CommandResult(False, "Mission: no mission")
        seq = int(seq) if seq else 1
        if not 1 <= seq <= total:
            return CommandResult(False, f"Mission: item {seq} not in 1..{total}")
        self._seq = seq
        if self._auto_active:
            self._start_item(seq)
        elif self._mstate == MissionState.COMPLETE:
            self._mstate = MissionState.NOT_STARTED
        self._publish()
        return CommandResult(True)

    def mission_start(self, first: int = 0, last: int = 0) -> CommandResult:
        """MAV_CMD_MISSION_START: AUTO from item ``first`` (0: where the mission is) to ``last`` (0: its end)."""
        total = self.mission.total
        if total == 0:
            return CommandResult(False, "AUTO: no mission")
        first, last = int(first), int(last)
        if not 0 <= first <= total or not 0 <= last <= total or (last and last < max(first, 1)):
            return CommandResult(False, f"Mission start: items {first}..{last} not in 1..{total}")
        if first:
            self._seq = first
            if self._mstate == MissionState.COMPLETE:
                self._mstate = MissionState.NOT_STARTED
        if self.mode != Mode.AUTO:
            res = self.set_mode(Mode.AUTO)
            if res.ok:
                self._last = last
            return res
        if not self.armed:
            return CommandResult(False, "Mission start: arm in GUIDED first")
        refusal = self._auto_refusal()
        if refusal:
            return CommandResult(False, refusal)
        self._last = last
        if first or not self._auto_active:
            self._auto_enter()
        return CommandResult(True)

    def drain_reached(self) -> list[int]:
        out = self._reached
        if out:  # asked every tick in AUTO: nothing to build when nothing was reached
            self._reached = []
        return out

    # -- entering and leaving AUTO (called by set_mode) ------------------------------------------------------
    def _auto_refusal(self) -> str:
        if self.mission.total == 0:
            return "AUTO: no mission"
        if self.armed and self.state == FlightState.ON_GROUND:
            first = self._first_nav(self._start_seq())
            if first is None or first.command != Cmd.NAV_TAKEOFF:
                return "Auto: Missing Takeoff Cmd"
        return ""

    def _start_seq(self) -> int:
        return 1 if self._mstate == MissionState.COMPLETE or self._seq < 1 else self._seq

    def _first_nav(self, seq: int) -> MissionItem | None:
        """The first NAV item from ``seq`` on, following jumps as they would be taken from a fresh start."""
        items = self.mission.items
        jumps: dict[int, int] = {}
        for _ in range(DO_CHAIN_MAX):
            if not 1 <= seq < len(items):
                return None
            it = items[seq]
            if it.command in NAV_CMDS:
                return it
            seq = self._after_do(it, jumps)
        return None

    def _auto_enter(self) -> None:
        """AUTO was selected: fly from the current item if armed, else wait for MISSION_START."""
        if self._mstate == MissionState.COMPLETE:
            self._jumps.clear()
            self._auto_limits = None
        self._seq = self._start_seq()
        if self.armed:
            self._auto_active = True
            self._start_item(self._seq)
        self._publish()

    def _auto_leave(self) -> None:
        """A mode change away from AUTO: pause at the current item."""
        if self._auto_active or self._mstate == MissionState.ACTIVE:
            self._auto_active = False
            self._mstate = MissionState.PAUSED
        self._publish()

    # -- the items ---------------------------------------------------------------------------------------------
    def _after_do(self, it: MissionItem, jumps: dict[int, int]) -> int:
        """The item after DO item ``it``: DO_JUMP's target while it has repeats left, else the next one."""
        if it.command == Cmd.DO_JUMP:
            done, repeat = jumps.get(it.seq, 0), int(it.param2)
            if repeat < 0 or done < repeat:
                jumps[it.seq] = done + 1
                return int(it.param1)
        return it.seq + 1

    def _do_item(self, it: MissionItem) -> None:
        if it.command == Cmd.DO_CHANGE_SPEED:
            kind, speed = int(it.param1), it.param2
            lim = self._auto_limits or self.ref_limits
            if speed == -2.0:
                lim = self.ref_limits
            elif speed > 0.0 and kind == SPEED_CLIMB:
                lim = dataclasses.replace(lim, climb_max_mps=speed)
            elif speed > 0.0 and kind == SPEED_DESCENT:
                lim = dataclasses.replace(lim, sink_max_mps=speed)
            self._auto_limits = lim
            self.reference.limits = lim

    def _start_item(self, seq: int) -> None:
        """Run DO items from ``seq`` up to the next NAV item and start that (or finish the mission)."""
        items = self.mission.items
        for _ in range(DO_CHAIN_MAX):
            if not 1 <= seq < len(items) or (self._last and seq > self._last):
                self._finish()
                return
            it = items[seq]
            if it.command in NAV_CMDS or it.command in DELAY_CMDS:
                break
            self._do_item(it)
            self._reached.append(seq)
            seq = self._after_do(it, self._jumps)
        else:
            self._event(Severity.WARNING, "Mission: jumps without a NAV item")
            self._finish()
            return
        self._seq, self._item = seq, it
        self._mstate = MissionState.ACTIVE
        self._item_reached, self._item_timer_s = False, 0.0
        self._item_alt_m = math.nan
        self._hold_s = 0.0
        if self._auto_limits is not None:
            self.reference.limits = self._auto_limits
        cmd = it.command
        if cmd in (Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_TIME):
            self._hold_s = max(it.param1, 0.0)
        elif cmd == Cmd.NAV_LOITER_UNLIM:
            self._hold_s = math.inf
        elif cmd in DELAY_CMDS:
            self._hold_s, self._item_reached = it.param1, True
            self._reached.append(seq)
        if cmd == Cmd.NAV_LAND:
            if self.state != FlightState.LANDING:
                self._start_landing()
        elif cmd == Cmd.NAV_RETURN_TO_LAUNCH:
            self._rtl_start()
        elif cmd not in DELAY_CMDS:
            alt = self._alt_of(it)
            self._item_alt_m = alt
            if cmd == Cmd.NAV_TAKEOFF and self.state == FlightState.ON_GROUND:
                self._begin_takeoff(alt)
            elif cmd == Cmd.NAV_TAKEOFF and alt <= self.target_alt_m:
                self._item_alt_m = self.target_alt_m  # ArduCopter: a takeoff below where it is completes there
            else:
                if self.state == FlightState.LANDING:  # AUTO entered from a descent: stop it where it is
                    est = self.estimation.estimate()
                    self.reference.reset(est.alt_m, est.climb_mps)
                    self._set_state(FlightState.IN_AIR)
                self._set_target(alt)
        self._event(Severity.INFO, f"Mission: {seq} {Cmd(cmd).name}")
        self._publish()

    def _alt_of(self, it: MissionItem) -> float:
        """The item's altitude above home: AMSL frames less the home altitude, 0 on a waypoint the current
        target; clamped to the altitudes the vehicle accepts."""
        z = it.z
        if it.frame in AMSL_FRAMES:
            z -= self.estimation.home_amsl_m()
        elif z == 0.0:
            z = self.target_alt_m
        return min(max(z, 0.5), self.params["ALT_MAX"])

    def _finish(self, landed: bool = False) -> None:
        """The mission is done: landed (a LAND or RTL item), or holding in LOITER."""
        self._mstate = MissionState.COMPLETE
        self._auto_active = False
        self._item = None
        self._event(Severity.INFO, "Mission complete")
        self._publish()
        if not landed and self.mode == Mode.AUTO and self.state != FlightState.ON_GROUND:
            self.set_mode(Mode.LOITER)

    def _auto_update(self, est: Estimate, dt_s: float) -> None:
        """The tick's part of AUTO (called while ``_auto_active``)."""
        if self.mode != Mode.AUTO or not self.armed:
            self._auto_leave()  # a failsafe changed the mode without set_mode, or a disarm
            return
        it = self._item
        if it is None:
            return
        if it.command in LANDING_ITEMS:
            return  # done at touchdown (_auto_landed)
        if not self._item_reached:
            if abs(est.alt_m - self._item_alt_m) > self.params["WP_ALT_ACC"]:
                return
            self._item_reached = True
            self._reached.append(self._seq)
            self._item_timer_s = 0.0
            if self._hold_s > 0.0:
                return
        else:
            self._item_timer_s += dt_s
            if self._item_timer_s < self._hold_s - HOLD_EPS_S:
                return
        self._start_item(self._seq + 1)

    def _auto_landed(self) -> None:
        """Touchdown in AUTO (called before the disarm): a LAND or RTL item is reached, and the mission done."""
        if self._auto_active and self._item is not None and self._item.command in LANDING_ITEMS:
            self._reached.append(self._seq)
            self._finish(landed=True)
        else:
            self._auto_leave()
