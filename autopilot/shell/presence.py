"""GCS presence: the ground stations heard (their HEARTBEATs) and the heartbeat-loss failsafe (FS_GCS_*)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from autopilot.core.flight import FlightCore
from autopilot.core.params import ParamSet
from autopilot.core.records import Failsafe
from autopilot.wire.dialect import MAV

from .outbox import Reply


class GcsPresence:
    """Collaborators: the flight core (the failsafe), the parameter table (FS_GCS_ENABLE, FS_GCS_TIMEOUT), the wall
    clock (presence is about an external peer) and what to do when the failsafe starts (report it at once)."""

    def __init__(
        self, core: FlightCore, param_table: ParamSet, wall_time: Callable[[], float], on_gcs_lost: Callable[[], None]
    ) -> None:
        self.core = core
        self.param_table = param_table
        self.wall_time = wall_time
        self.on_gcs_lost = on_gcs_lost  # report the failsafe at once (a HEARTBEAT showing CRITICAL)
        self.last_gcs_heartbeat_wall: float | None = None
        self.gcs_sysids: set[int] = set()

    def handlers(self) -> dict[str, Callable[[Any, Reply], None]]:
        return {"HEARTBEAT": self.on_heartbeat}

    def on_heartbeat(self, msg: Any, reply: Reply) -> None:
        if msg.type == MAV.MAV_TYPE_GCS:
            self.last_gcs_heartbeat_wall = self.wall_time()
            self.gcs_sysids.add(msg.get_srcSystem())

    def check_link(self) -> None:
        """Wall-clock task: the GCS heartbeat-loss failsafe, armed only once a GCS has been heard (FS_GCS_*)."""
        last = self.last_gcs_heartbeat_wall
        if last is None:
            return
        lost = self.wall_time() - last > self.param_table["FS_GCS_TIMEOUT"]
        action = int(self.param_table["FS_GCS_ENABLE"])
        active = bool(self.core.failsafes & Failsafe.GCS)
        if lost and action and not active:
            self.core.gcs_lost(action)
            self.on_gcs_lost()
        elif not lost and active:
            self.core.gcs_regained()
