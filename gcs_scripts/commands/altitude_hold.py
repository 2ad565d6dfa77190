"""What ``takeoff`` and ``goto`` share: command an altitude, then wait until it is held (``--tol`` for ``--hold``
seconds of vehicle time). Each of the two modules declares one :class:`AltitudeHold` and exports its methods."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .. import cli_support
from ..cli_support import Context, Result


@dataclass(frozen=True)
class AltitudeHold:
    """One such subcommand: its procedure (from :mod:`gcs_scripts.procedures`), the live status line's label, the
    ``--alt`` option (``alt_default`` None: required), the result's opening words (``{alt}`` the target, m) and
    what the time to hold is counted from."""

    procedure: Callable[..., dict]
    label: str
    alt_help: str
    alt_default: float | None
    done_text: str
    after: str

    def add_arguments(self, ap) -> None:
        alt = {"required": True} if self.alt_default is None else {"default": self.alt_default}
        ap.add_argument("--alt", type=cli_support.finite_float, help=self.alt_help, **alt)
        cli_support.add_hold_options(ap)
        cli_support.add_vehicle_options(ap, timeout_s=120.0)
        cli_support.add_json_option(ap)

    def run(self, ctx: Context) -> Result:
        a = ctx.args
        data = cli_support.fly(ctx, self.procedure, self.label, a.alt, a.tol, max(a.hold, 0.0), truth=a.truth)
        return Result(data, self.done_text.format(alt=a.alt) + cli_support.held_text(a, data, self.after))
