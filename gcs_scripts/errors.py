"""The client's errors. Each carries what happened as fields, so a caller words it its own way without reading
the message: the command-line tools map these to exit codes and one-line messages (:mod:`gcs_scripts.cli_support`).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

RESULTS = {v.name.replace("MAV_RESULT_", ""): k for k, v in mavlink.enums["MAV_RESULT"].items()}
RESULT_NAMES = {k: v for v, k in RESULTS.items()}


class VehicleError(RuntimeError):
    """Base of the client's errors."""


class NoVehicle(VehicleError):
    """No vehicle answered. ``url``: the link. ``waiting_for``: what did not come within ``budget_s`` of wall time,
    ``"link"`` (a TCP server that never accepted; ``cause`` is the last socket error) or ``"heartbeat"``; empty
    when it did not time out (a link that cannot be opened at all, or the client's watchdog)."""

    def __init__(
        self, message: str, url: str = "", waiting_for: str = "", cause: str = "", budget_s: float | None = None
    ) -> None:
        super().__init__(message)
        self.url, self.waiting_for, self.cause, self.budget_s = url, waiting_for, cause, budget_s


class WaitTimeout(VehicleError, TimeoutError):
    """A wait did not complete in vehicle time or wall time."""


class CommandError(VehicleError):
    """A command the vehicle did not accept. ``command``: the MAV_CMD id; ``result``: its MAV_RESULT, None when no
    COMMAND_ACK came; ``reason``: what the vehicle said why (its STATUSTEXT), or how often the client tried."""

    def __init__(self, command: int, result: int | None, reason: str = "") -> None:
        self.command, self.result, self.reason = command, result, reason
        super().__init__(f"command {command}: {self.outcome}")

    @property
    def command_name(self) -> str:
        """The MAV_CMD name without its prefix (``NAV_TAKEOFF``), or the number for a command not in the dialect."""
        entry = mavlink.enums["MAV_CMD"].get(self.command)
        return entry.name.replace("MAV_CMD_", "") if entry is not None else str(self.command)

    @property
    def result_name(self) -> str:
        """The MAV_RESULT name without its prefix (``DENIED``), or ``no COMMAND_ACK``."""
        return "no COMMAND_ACK" if self.result is None else RESULT_NAMES.get(self.result, str(self.result))

    @property
    def outcome(self) -> str:
        """The result with the reason, e.g. ``DENIED (PreArm: baro not healthy)``."""
        return self.result_name + (f" ({self.reason})" if self.reason else "")
