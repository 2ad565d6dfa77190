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


def run(ctx: Context) -> Result:
    a = ctx.args
    silence_s = a.timeout
    c = ctx.vehicle()
    tracker = StatusTracker(c)
    period_s = 1.0 / a.rate
    rows: list[dict] = []
    live = not ctx.json and not a.csv
    if a.csv and not ctx.json:
        ctx.out.write(",".join(CSV_FIELDS) + "\n")
        ctx.out.flush()
    t_first = t_start = next_t = None
    last_msg_wall = time.monotonic()
    # At 1x a --duration takes that long on the wall clock; faster lockstep only shortens it.
    wall_end = None if a.duration is None else time.monotonic() + silence_s + a.duration
    interrupted = False
    try:
        while True:
            msg = c.recv(timeout_s=0.5)
            now = time.monotonic()
            if msg is None:
                if now - last_msg_wall > silence_s:
                    raise GcsError(f"vehicle lost: no message for {silence_s:g} s", samples=len(rows))
                continue
            last_msg_wall = now
            t = c.state.time_s
            if not math.isfinite(t):
                continue
            if t_first is None:
                t_first = t
            if t_start is None:
                # Start once the picture is complete (landed state, altitude, thrust and estimator reported), or
                # after 1 s anyway.
                st = c.state
                incomplete = (
                    st.landed == "UNDEFINED"
                    or not math.isfinite(st.alt_m)
                    or not math.isfinite(st.thrust_pct)
                    or tracker.est.valid is None
                )
                if incomplete and t - t_first < FIRST_SAMPLE_WAIT_S:
                    continue
                t_start = next_t = t
            if t + 1e-9 >= next_t:
                row = tracker.row()
                rows.append(row)
                next_t = next_t + period_s if t - next_t < period_s else t + period_s
                if ctx.json:
                    pass
                elif a.csv:
                    ctx.out.write(",".join(csv_value(row[k]) for k in CSV_FIELDS) + "\n")
                    ctx.out.flush()
                elif ctx.progress.tty:
                    ctx.progress.show(format_line(row), force=True)
                else:
                    ctx.out.write(format_line(row) + "\n")
                    ctx.out.flush()
            if a.duration is not None:
                if t - t_start >= a.duration:
                    break
                if now > wall_end:
                    raise GcsError(
                        f"--duration {a.duration:g} s of vehicle time not reached within "
                        f"{silence_s + a.duration:g} s of wall time",
                        samples=len(rows),
                    )
    except KeyboardInterrupt:
        interrupted = True  # Ctrl-C is how a person ends an open-ended monitor: not an error
    ctx.progress.done()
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
