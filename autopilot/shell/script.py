"""Scripted commands (``--script``, see :func:`.cli.parse_script`): each runs at its vehicle time through the command
handler a ground station's command goes through."""

from __future__ import annotations

from autopilot.core.records import Severity
from autopilot.wire.dialect import MAV

from .commands import CommandHandler
from .outbox import Outbox


class ScriptRunner:
    """Scripted commands (``--script``) run at their vehicle time through the normal command handler; their
    answers go to every link, and each result is reported by a STATUSTEXT."""

    def __init__(self, script: list, commands: CommandHandler, outbox: Outbox) -> None:
        self.pending = sorted(script, key=lambda tc: tc[0])
        self.commands = commands
        self.outbox = outbox
        self.reply = outbox.reply_to(None)

    def __bool__(self) -> bool:
        return bool(self.pending)

    def run(self, vehicle_time_s: float) -> None:
        while self.pending and self.pending[0][0] <= vehicle_time_s + 1e-9:
            _t, cmd = self.pending.pop(0)
            result, reason = self.commands.handle(cmd, self.reply)
            self.outbox.statustext(
                Severity.INFO if result == MAV.MAV_RESULT_ACCEPTED else Severity.WARNING,
                f"script cmd {cmd.command}: result {result}" + (f" ({reason})" if reason else ""),
            )
