"""Mode numbers and names per identity: data a table lists, not branches.

The core's modes are :class:`~autopilot.core.records.Mode` (ArduCopter's numbers, which the shell sends as they are);
an identity's table maps the numbers and names a ground station uses to them. ArduCopter's table is the enum itself
(``mode.h`` ``Mode::Number``); another autopilot's (PX4's custom modes) is another :class:`ModeTable` over the same
modes.
"""

from __future__ import annotations

from typing import NamedTuple

from .records import Mode


class ModeEntry(NamedTuple):
    number: int  # as the identity's ground stations send and show it (HEARTBEAT custom_mode, DO_SET_MODE)
    name: str
    mode: Mode  # the core's mode it selects


class ModeTable:
    """Lookup both ways between an identity's numbers and the core's modes."""

    def __init__(self, identity: str, entries: tuple[ModeEntry, ...]) -> None:
        self.identity = identity
        self.entries = entries
        self._by_number = {e.number: e for e in entries}
        self._by_mode = {e.mode: e for e in entries}

    def mode_of(self, number: int) -> Mode | None:
        entry = self._by_number.get(number)
        return entry.mode if entry is not None else None

    def number_of(self, mode: Mode) -> int:
        return self._by_mode[mode].number

    def name_of(self, mode: Mode) -> str:
        return self._by_mode[mode].name


ARDUCOPTER_MODES = ModeTable("ArduCopter", tuple(ModeEntry(int(m), m.name, m) for m in Mode))
