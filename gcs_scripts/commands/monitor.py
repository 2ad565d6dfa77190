"""``vtol-gcs monitor``: a live line of mode, altitude, climb, thrust and estimator health.

Samples at ``--rate`` per second of *vehicle* time. On a terminal the line is rewritten in place, otherwise one
line per sample; ``--csv`` prints a CSV header and one row per sample instead; ``--json`` prints, at the end,
one object holding every sample. ``--duration`` stops after that much vehicle time (default: until Ctrl-C).
``--timeout`` bounds the connection and any silence of the vehicle: a lost link is an error.
"""

from __future__ import annotations

import math
import sys
import time

from .. import cli_support
from ..cli_support import Context, GcsError, Result
from ..status import CSV_FIELDS, StatusTracker, csv_value, format_line

NAME = "monitor"
FIRST_SAMPLE_WAIT_S = 1.0  # vehicle time
HELP = "a live line of mode, altitude, climb, thrust and estimator health (--csv for rows)"


def add_arguments(ap) -> None:
    ap.add_argument(
        "--duration",
        type=cli_support.positive_float,
        default=None,
        help="stop after this many seconds of vehicle time (default: until Ctrl-C)",
    )
    ap.add_argument(
        "--rate", type=cli_support.positive_float, default=2.0, help="samples per second of vehicle time (default 2)"
    )
    ap.add_argument("--csv", action="store_true", help="print CSV rows (header first) instead of a live line")
    cli_support.add_vehicle_options(ap, timeout_s=10.0)
    cli_support.add_json_option(ap)


class _Sampler:
    """Takes a sample every ``period_s`` of vehicle time, from the first complete picture on, and prints it as
    the options ask (nothing with --json, a CSV row, the live line, or a line)."""

    def __init__(self, ctx: Context, tracker: StatusTracker, period_s: float) -> None:
        self.ctx, self.tracker, self.period_s = ctx, tracker, period_s
        self.rows: list[dict] = []
        self.t_first: float | None = None
        self.t_start: float | None = None
        self.next_t = math.inf

    def started(self, t: float) -> bool:
        """Start once the picture is complete (landed state, altitude, thrust and estimator reported), or after
        ``FIRST_SAMPLE_WAIT_S`` anyway."""
        if self.t_first is None:
            self.t_first = t
        if self.t_start is None:
            st = self.tracker.client.state
            incomplete = (
                st.landed == "UNDEFINED"
                or not math.isfinite(st.alt_m)
                or not math.isfinite(st.thrust_pct)
                or self.tracker.est.valid is None
            )
            if incomplete and t - self.t_first < FIRST_SAMPLE_WAIT_S:
                return False
            self.t_start = self.next_t = t
        return True

    def offer(self, t: float) -> None:
        """A sample at vehicle time ``t`` if one is due."""
        if t + 1e-9 < self.next_t:
            return
        row = self.tracker.row()
        self.rows.append(row)
        self.next_t = self.next_t + self.period_s if t - self.next_t < self.period_s else t + self.period_s
        ctx = self.ctx
        if ctx.json:
            return
        if ctx.args.csv:
            ctx.out.write(",".join(csv_value(row[k]) for k in CSV_FIELDS) + "\n")
            ctx.out.flush()
        elif ctx.progress.tty:
            ctx.progress.show(format_line(row), force=True)
        else:
            ctx.out.write(format_line(row) + "\n")
            ctx.out.flush()


def _sample(ctx: Context, sampler: _Sampler) -> None:
    """Read the vehicle until --duration of vehicle time (or forever); a silence of --timeout is an error."""
    a, c = ctx.args, sampler.tracker.client
    silence_s = a.timeout
    last_msg_wall = time.monotonic()
    # At 1x a --duration takes that long on the wall clock; faster lockstep only shortens it.
    wall_end = math.inf if a.duration is None else time.monotonic() + silence_s + a.duration
    while True:
        msg = c.recv(timeout_s=0.5)
        now = time.monotonic()
        if msg is None:
            if now - last_msg_wall > silence_s:
                raise GcsError(f"vehicle lost: no message for {silence_s:g} s", samples=len(sampler.rows))
            continue
        last_msg_wall = now
        t = c.state.time_s
        if not math.isfinite(t) or not sampler.started(t):
            continue
        sampler.offer(t)
        if a.duration is not None:
            if t - sampler.t_start >= a.duration:
                return
            if now > wall_end:
                raise GcsError(
                    f"--duration {a.duration:g} s of vehicle time not reached within "
                    f"{silence_s + a.duration:g} s of wall time",
                    samples=len(sampler.rows),
                )


def run(ctx: Context) -> Result:
    a = ctx.args
    sampler = _Sampler(ctx, StatusTracker(ctx.vehicle()), 1.0 / a.rate)
    live = not ctx.json and not a.csv
    if a.csv and not ctx.json:
        ctx.out.write(",".join(CSV_FIELDS) + "\n")
        ctx.out.flush()
    interrupted = False
    try:
        _sample(ctx, sampler)
    except KeyboardInterrupt:
        interrupted = True  # Ctrl-C is how a person ends an open-ended monitor: not an error
    ctx.progress.done()
    rows = sampler.rows
    span = (rows[-1]["time_s"] - rows[0]["time_s"]) if rows else 0.0
    data = {
        "samples": len(rows),
        "span_s": span,
        "interrupted": interrupted,
        "last": rows[-1] if rows else None,
        "rows": rows,
    }
    # On a terminal the live line is gone once it ends: say what was seen. Elsewhere every line is still there.
    text = f"{len(rows)} samples over {span:.1f} s of vehicle time" if live and ctx.progress.tty and rows else ""
    return Result(data, text)


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
