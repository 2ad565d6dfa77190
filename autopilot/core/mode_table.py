"""Mode numbers and names per identity: data a table lists, not branches.

The core's modes are :class:`~autopilot.core.records.Mode` (ArduCopter's numbers, which the ArduCopter table sends
as they are); an identity's table maps the numbers and names a ground station uses to them. ArduCopter's table is
the enum itself (``mode.h`` ``Mode::Number``) without PX4's two; PX4's (its custom modes, ``px4_custom_mode.h``) is
another :class:`ModeTable` over the same modes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

from .records import Mode


class ModeEntry(NamedTuple):
    number: int  # as the identity's ground stations send and show it (HEARTBEAT custom_mode, DO_SET_MODE)
    name: str
    mode: Mode  # the core's mode it selects


class ModeTable:
    """Lookup both ways between an identity's numbers and the core's modes.

    ``shown_as``: core modes the identity has no number for, shown (HEARTBEAT, texts) as another mode's entry but
    never selected by it (PX4 has no BRAKE: a failsafe's brake shows as Hold). ``mission_takes_off``: a mission
    started on the ground without a takeoff item takes off first (PX4's), instead of being refused (ArduCopter's
    "Missing Takeoff Cmd")."""

    def __init__(self, identity: str, entries: tuple[ModeEntry, ...], shown_as: Mapping[Mode, Mode] | None = None,
                 mission_takes_off: bool = False) -> None:  # fmt: skip
        self.identity = identity
        self.entries = entries
        self.mission_takes_off = mission_takes_off
        self._by_number = {e.number: e for e in entries}
        self._by_mode = {e.mode: e for e in entries}
        self.shown_as = dict(shown_as or {})
        for mode, shown in self.shown_as.items():
            self._by_mode.setdefault(mode, self._by_mode[shown])

    def __contains__(self, mode: object) -> bool:
        """``mode`` can be selected under this identity (an entry of its own, not only shown as another)."""
        return any(e.mode == mode for e in self.entries)

    def mode_of(self, number: float) -> Mode | None:
        """The mode numbered ``number`` (anything ``int()`` takes: a command's float parameter); None for none."""
        try:
            entry = self._by_number.get(int(number))
        except (ValueError, TypeError, OverflowError):  # NaN, infinite, not a number
            return None
        return entry.mode if entry is not None else None

    def number_of(self, mode: Mode) -> int:
        return self._by_mode[mode].number

    def name_of(self, mode: Mode) -> str:
        return self._by_mode[mode].name

    def listing(self) -> str:
        """The modes there are, with their numbers (for refusals)."""
        return ", ".join(f"{e.name} {e.number}" for e in self.entries)


ARDUCOPTER_MODES = ModeTable(
    "ArduCopter", tuple(ModeEntry(int(m), m.name, m) for m in Mode if m not in (Mode.TAKEOFF, Mode.OFFBOARD))
)


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """HEARTBEAT.custom_mode as PX4 packs it (``px4_custom_mode.h``, union px4_custom_mode): two reserved bytes,
    then main_mode in byte 2 and sub_mode in byte 3."""
    return (main_mode << 16) | (sub_mode << 24)


# PX4_CUSTOM_MAIN_MODE and PX4_CUSTOM_SUB_MODE_AUTO (px4_custom_mode.h).
PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD = 2, 3, 4, 6
PX4_AUTO_TAKEOFF, PX4_AUTO_LOITER, PX4_AUTO_MISSION, PX4_AUTO_RTL, PX4_AUTO_LAND = 2, 3, 4, 5, 6

# PX4's modes on the vertical axis, named as QGroundControl and MAVSDK show them. Hold (AUTO.LOITER) is GUIDED:
# where PX4 holds after a takeoff, a reposition or an offboard stop, it takes altitude targets (DO_REPOSITION).
PX4_MODES = ModeTable(
    "PX4",
    (
        ModeEntry(px4_custom_mode(PX4_MAIN_ALTCTL), "Altitude", Mode.ALT_HOLD),
        ModeEntry(px4_custom_mode(PX4_MAIN_POSCTL), "Position", Mode.LOITER),
        ModeEntry(px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER), "Hold", Mode.GUIDED),
        ModeEntry(px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF), "Takeoff", Mode.TAKEOFF),
        ModeEntry(px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_LAND), "Land", Mode.LAND),
        ModeEntry(px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_RTL), "Return", Mode.RTL),
        ModeEntry(px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_MISSION), "Mission", Mode.AUTO),
        ModeEntry(px4_custom_mode(PX4_MAIN_OFFBOARD), "Offboard", Mode.OFFBOARD),
    ),
    shown_as={Mode.BRAKE: Mode.GUIDED},
    mission_takes_off=True,
)
