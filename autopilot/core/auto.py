"""AUTO: flying the stored mission, item by item (ArduCopter's ``mode_auto.cpp`` and ``AP_Mission`` on one axis).

The mission runner, a part: it keeps the mission and AUTO's progress, takes the vehicle's situation as arguments
(armed, the flight state, the estimate, home) and steers through the collaborators it is built with
(:mod:`.steering`, RTL's sequence). Where the mission's end asks for another mode (LOITER) it returns that mode for
the core to select. The AUTO mode (:mod:`.modes`) runs it each tick. The rules:

- AUTO is entered by a mode change or MAV_CMD_MISSION_START. It needs a mission. Armed on the ground, the first
  NAV item to fly must be NAV_TAKEOFF (ArduCopter refuses with "Missing Takeoff Cmd"); with ``takes_off`` (PX4's
  rule) any first item is flown, an altitude item taking off to its altitude first. Disarmed it may be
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
from .records import CommandResult, FlightState, Mode, Severity
from .reference import ReferenceLimits
from .rtl import RtlSequence
from .steering import Steering, begin_takeoff, start_landing

DO_CHAIN_MAX = 64  # DO items run in one tick before a NAV item; more is a loop of jumps with nothing to fly
HOLD_EPS_S = 1e-9  # a hold of n ticks ends on its n-th tick, whatever the sum of dt rounds to
LANDING_ITEMS = (Cmd.NAV_LAND, Cmd.NAV_RETURN_TO_LAUNCH)


class MissionRunner:
    """The stored mission and AUTO's progress through it. Published for the core: :attr:`mission` and
    :attr:`status` (MISSION_CURRENT's content, the same object until it changes)."""

    def __init__(self, steering: Steering, rtl: RtlSequence, takes_off: bool = False) -> None:
        self._steer = steering
        self.takes_off = takes_off  # PX4's rule (see the module docstring)
        self._rtl = rtl
        self.mission = Mission()
        self._seq = 0  # the current item (1..total), 0 with no mission
        self._last = 0  # the last item to fly (MISSION_START's last_item), 0 the mission's end
        self._mstate = MissionState.NO_MISSION
        self._in_auto = False  # the vehicle is in AUTO (flying it or not)
        self._active = False  # an item is being flown (AUTO and armed, not paused)
        self._item: MissionItem | None = None
        self._item_alt_m = math.nan  # the item's altitude above home, NaN for items without one
        self._item_reached = False
        self._item_timer_s = 0.0
        self._hold_s = 0.0  # the item's hold once reached (inf: until the mode changes)
        self._jumps: dict[int, int] = {}  # DO_JUMP seq -> jumps done
        self._auto_limits: ReferenceLimits | None = None  # DO_CHANGE_SPEED's, for the rest of the mission
        self._reached: list[int] = []
        self.status = MissionStatus(0, 0, MissionState.NO_MISSION, MISSION_MODE_SUSPENDED, 0)

    # -- the mission store -----------------------------------------------------------------------------
    def _publish(self) -> None:
        m = self.mission
        mode = MISSION_MODE_ACTIVE if self._in_auto else MISSION_MODE_SUSPENDED
        st = MissionStatus(self._seq, m.total, self._mstate, mode, m.opaque_id)
        if st != self.status:
            self.status = st

    def set_mission(self, mission: Mission, est: Estimate, state: FlightState, home_amsl_m: float) -> Mode | None:
        """Replace the mission. In AUTO the current item (or the last one, if fewer) starts again. Returns the mode
        to select (LOITER: the mission cleared in flight, or done), else None."""
        self.mission = mission
        self._jumps.clear()
        then = None
        if mission.total == 0:
            self._seq, self._mstate = 0, MissionState.NO_MISSION
            if self._active:
                self._active = False
                self._steer.events.add(Severity.WARNING, "Mission cleared: LOITER")
                then = Mode.LOITER
        elif self._active:
            self._seq = min(max(self._seq, 1), mission.total)
            then = self._start_item(self._seq, est, state, home_amsl_m)
        else:
            self._seq, self._mstate = 1, MissionState.NOT_STARTED
        self._last = 0
        self._publish()
        return then

    def clear_refusal(self) -> str:
        return "Mission: cannot clear in AUTO" if self._in_auto else ""

    def set_current(self, seq: int, est: Estimate, state: FlightState, home_amsl_m: float
                    ) -> tuple[CommandResult, Mode | None]:  # fmt: skip
        """Make item ``seq`` current (MISSION_SET_CURRENT); in AUTO it is flown at once. Seq 0 means item 1, as
        home is not flown."""
        total = self.mission.total
        if total == 0:
            return CommandResult(False, "Mission: no mission"), None
        seq = int(seq) if seq else 1
        if not 1 <= seq <= total:
            return CommandResult(False, f"Mission: item {seq} not in 1..{total}"), None
        self._seq = seq
        then = None
        if self._active:
            then = self._start_item(seq, est, state, home_amsl_m)
        elif self._mstate == MissionState.COMPLETE:
            self._mstate = MissionState.NOT_STARTED
        self._publish()
        return CommandResult(True), then

    def start_refusal(self, first: int, last: int) -> str:
        """MAV_CMD_MISSION_START's items checked; a valid ``first`` becomes the current item."""
        total = self.mission.total
        if total == 0:
            return "AUTO: no mission"
        first, last = int(first), int(last)
        if not 0 <= first <= total or not 0 <= last <= total or (last and last < max(first, 1)):
            return f"Mission start: items {first}..{last} not in 1..{total}"
        if first:
            self._seq = first
            if self._mstate == MissionState.COMPLETE:
                self._mstate = MissionState.NOT_STARTED
        return ""

    def flying(self) -> bool:
        """An item is being flown (AUTO and armed, not paused)."""
        return self._active

    def set_last(self, last: int) -> None:
        self._last = last

    def restart(self, first: int, last: int, armed: bool, est: Estimate, state: FlightState, home_amsl_m: float
                ) -> tuple[CommandResult, Mode | None]:  # fmt: skip
        """MISSION_START in AUTO (its items checked): fly from ``first`` (0: the current item, unless flying)."""
        if not armed:
            return CommandResult(False, "Mission start: arm in GUIDED first"), None
        refusal = self.refusal(armed, state)
        if refusal:
            return CommandResult(False, refusal), None
        self._last = last
        then = self.enter(armed, est, state, home_amsl_m) if first or not self._active else None
        return CommandResult(True), then

    def drain_reached(self) -> list[int]:
        out = self._reached
        if out:  # asked every tick in AUTO: nothing to build when nothing was reached
            self._reached = []
        return out

    # -- entering and leaving AUTO ----------------------------------------------------------------------------
    def refusal(self, armed: bool, state: FlightState) -> str:
        """Why AUTO cannot be entered now ("" when it can)."""
        if self.mission.total == 0:
            return "AUTO: no mission"
        if armed and state == FlightState.ON_GROUND and not self.takes_off:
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

    def enter(self, armed: bool, est: Estimate, state: FlightState, home_amsl_m: float) -> Mode | None:
        """AUTO was selected (or MISSION_START in AUTO): fly from the current item if armed, else wait for
        MISSION_START. Returns the mode to select when the mission ends at once, else None."""
        self._in_auto = True
        if self._mstate == MissionState.COMPLETE:
            self._jumps.clear()
            self._auto_limits = None
        self._seq = self._start_seq()
        then = None
        if armed:
            self._active = True
            then = self._start_item(self._seq, est, state, home_amsl_m)
        self._publish()
        return then

    def leave(self) -> None:
        """A mode change away from AUTO: pause at the current item."""
        self._in_auto = False
        self._pause()

    def _pause(self) -> None:
        if self._active or self._mstate == MissionState.ACTIVE:
            self._active = False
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
            pos = self._steer.pos
            lim = self._auto_limits or pos.default_limits()
            if speed == -2.0:
                lim = pos.default_limits()
            elif speed > 0.0 and kind == SPEED_CLIMB:
                lim = dataclasses.replace(lim, climb_max_mps=speed)
            elif speed > 0.0 and kind == SPEED_DESCENT:
                lim = dataclasses.replace(lim, sink_max_mps=speed)
            self._auto_limits = lim
            pos.use_limits(lim)

    def _start_item(self, seq: int, est: Estimate, state: FlightState, home_amsl_m: float) -> Mode | None:
        """Run DO items from ``seq`` up to the next NAV item and start that (or finish the mission: the mode to
        select then, else None)."""
        items = self.mission.items
        for _ in range(DO_CHAIN_MAX):
            if not 1 <= seq < len(items) or (self._last and seq > self._last):
                return self._finish(state)
            it = items[seq]
            if it.command in NAV_CMDS or it.command in DELAY_CMDS:
                break
            self._do_item(it)
            self._reached.append(seq)
            seq = self._after_do(it, self._jumps)
        else:
            self._steer.events.add(Severity.WARNING, "Mission: jumps without a NAV item")
            return self._finish(state)
        self._seq, self._item = seq, it
        self._mstate = MissionState.ACTIVE
        self._item_reached, self._item_timer_s = False, 0.0
        self._item_alt_m = math.nan
        self._hold_s = 0.0
        steer = self._steer
        if self._auto_limits is not None:
            steer.pos.use_limits(self._auto_limits)
        cmd = it.command
        if cmd in (Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_TIME):
            self._hold_s = max(it.param1, 0.0)
        elif cmd == Cmd.NAV_LOITER_UNLIM:
            self._hold_s = math.inf
        elif cmd in DELAY_CMDS:
            self._hold_s, self._item_reached = it.param1, True
            self._reached.append(seq)
        if cmd == Cmd.NAV_LAND:
            if state != FlightState.LANDING:
                start_landing(steer, est)
        elif cmd == Cmd.NAV_RETURN_TO_LAUNCH:
            self._rtl.start(est)
        elif cmd not in DELAY_CMDS:
            alt = self._alt_of(it, home_amsl_m)
            self._item_alt_m = alt
            target = steer.pos.target()
            if state == FlightState.ON_GROUND and (cmd == Cmd.NAV_TAKEOFF or self.takes_off):
                begin_takeoff(steer, est, alt)
            elif cmd == Cmd.NAV_TAKEOFF and alt <= target:
                self._item_alt_m = target  # ArduCopter: a takeoff below where it is completes there
            else:
                if state == FlightState.LANDING:  # AUTO entered from a descent: stop it where it is
                    steer.pos.restart(est.alt_m, est.climb_mps)
                    steer.landed.set_state(FlightState.IN_AIR)
                steer.pos.set_target(alt)
        steer.events.add(Severity.INFO, f"Mission: {seq} {Cmd(cmd).name}")
        self._publish()
        return None

    def _alt_of(self, it: MissionItem, home_amsl_m: float) -> float:
        """The item's altitude above home: AMSL frames less the home altitude, 0 on a waypoint the current
        target; clamped to the altitudes the vehicle accepts."""
        z = it.z
        if it.frame in AMSL_FRAMES:
            z -= home_amsl_m
        elif z == 0.0:
            z = self._steer.pos.target()
        return min(max(z, 0.5), self._steer.params["ALT_MAX"])

    def _finish(self, state: FlightState, landed: bool = False) -> Mode | None:
        """The mission is done: landed (a LAND or RTL item), or holding in LOITER (returned, to select)."""
        self._mstate = MissionState.COMPLETE
        self._active = False
        self._item = None
        self._steer.events.add(Severity.INFO, "Mission complete")
        self._publish()
        if not landed and self._in_auto and state != FlightState.ON_GROUND:
            return Mode.LOITER
        return None

    def update(self, est: Estimate, state: FlightState, armed: bool, dt_s: float, home_amsl_m: float) -> Mode | None:
        """The tick's part of AUTO (while :meth:`flying`): the current item reached, held, the next one started.
        Returns the mode to select when the mission ends in flight, else None."""
        if not armed:
            self._pause()
            return None
        it = self._item
        if it is None or it.command in LANDING_ITEMS:
            return None  # nothing to fly, or done at touchdown (touchdown())
        if not self._item_reached:
            if abs(est.alt_m - self._item_alt_m) > self._steer.params["WP_ALT_ACC"]:
                return None
            self._item_reached = True
            self._reached.append(self._seq)
            self._item_timer_s = 0.0
            if self._hold_s > 0.0:
                return None
        else:
            self._item_timer_s += dt_s
            if self._item_timer_s < self._hold_s - HOLD_EPS_S:
                return None
        return self._start_item(self._seq + 1, est, state, home_amsl_m)

    def touchdown(self, state: FlightState) -> None:
        """Touchdown (before the disarm): in AUTO a LAND or RTL item is reached, and the mission done."""
        if not self._active:
            return
        if self._item is not None and self._item.command in LANDING_ITEMS:
            self._reached.append(self._seq)
            self._finish(state, landed=True)
        else:
            self._pause()
