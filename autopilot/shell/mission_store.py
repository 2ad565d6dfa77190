"""The instance's mission on disk: ``missions.json`` in the state dir, beside ``params.json``."""

from __future__ import annotations

import pathlib

from autopilot.core.mission import Mission

from .state_file import StateFile

_FILE_FORMAT = "vtol-sitl-mission"
_FILE_VERSION = 1


class MissionStore:
    """The instance's mission in ``missions.json`` (atomic, see :class:`~.state_file.StateFile`), home included
    as uploaded. Written after every completed upload and every clear, before the ACK goes out, so an accepted
    mission is on disk."""

    def __init__(self, path: pathlib.Path) -> None:
        self.path = pathlib.Path(path)
        self._file = StateFile(self.path, _FILE_FORMAT, "a mission file", fallback="no mission")

    def load(self, alt_max_m: float) -> tuple[Mission, str | None]:
        """(the stored mission, or an empty one; a one-line warning or None). A bad file is set aside."""
        doc, warning = self._file.read()
        if doc is None:
            return Mission(), warning
        items = doc.get("items")
        if not isinstance(items, list):
            return Mission(), self._file.set_aside("not a mission file")
        try:
            mission, check = Mission.from_json(items, alt_max_m)
        except (TypeError, ValueError) as exc:  # a field of the wrong type
            return Mission(), self._file.set_aside(f"not a mission file ({type(exc).__name__})")
        if mission is None:
            return Mission(), self._file.set_aside(f"refused ({check.reason})")
        return mission, None

    def save(self, mission: Mission) -> None:
        self._file.write({"format": _FILE_FORMAT, "version": _FILE_VERSION, "items": mission.to_json()})
