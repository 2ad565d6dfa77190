"""A sweep's mission: the ``[scenario] plan`` file (QGroundControl ``.plan`` or ``QGC WPL 110``) read as the ground
station reads it and checked as the vehicle checks an upload, so a sweep flies exactly what ``vtol-gcs mission
upload`` would, and a plan the vehicle would refuse is refused before any run."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from autopilot.core.mission import RELATIVE_FRAMES, Cmd, Mission, MissionItem
from autopilot.core.params import SPECS
from gcs_scripts.mission_files import MissionFileError, read_mission


def load_plan(path: Path) -> tuple[tuple[MissionItem, ...], float]:
    """The plan's items (home first) and its first NAV_TAKEOFF's altitude above home (the step the takeoff
    figures are about); raises ValueError with one line."""
    try:
        items = [MissionItem(**asdict(it)) for it in read_mission(path).items]
    except MissionFileError as exc:
        raise ValueError(str(exc)) from None
    except OSError as exc:
        raise ValueError(f"{path}: {exc.strerror}") from None
    mission, check = Mission.checked(items, SPECS["ALT_MAX"].default)
    if mission is None:
        raise ValueError(f"{path}: the vehicle would refuse it ({check.result.name}): {check.reason}")
    takeoff = next((it for it in mission.items[1:] if it.command == Cmd.NAV_TAKEOFF), None)
    if takeoff is None or takeoff.frame not in RELATIVE_FRAMES:
        raise ValueError(f"{path}: a sweep's mission must start from the ground with a relative-frame NAV_TAKEOFF")
    return mission.items, float(takeoff.z)
