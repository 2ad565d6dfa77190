"""``vtol-gcs stick``: the throttle stick from the keyboard (or a fixed one), streamed as MANUAL_CONTROL.

In ALT_HOLD and LOITER the vehicle flies the stick as ArduCopter does: mid stick holds, above the dead zone (THR_DZ)
it climbs up to PILOT_SPEED_UP, below it descends up to PILOT_SPEED_DN. Interactive (on a terminal): up arrow or
``w`` raises the stick a tenth, down arrow or ``s`` lowers it, space centres it, ``q`` ends. ``--throttle 0.8
--for 5`` holds a fixed stick for that many seconds of vehicle time instead (tests and scripts). The stick is sent
``--rate`` times a second of wall time (default 20), as a joystick does; at the end it is released (MANUAL_CONTROL
z = INT16_MAX, or channel 3 = 0 with ``--rc``), so the vehicle holds and the stick-loss failsafe (RC_OVERRIDE_TIME,
FS_THR_ENABLE) does not start. ``--rc`` sends RC_CHANNELS_OVERRIDE channel 3 (1000 + 1000 × stick µs) instead.
``--mode`` selects a mode first. Sticks count only from the ground station in control (SYSID_MYGCS, 255 by
default: this tool's system id).
"""

from __future__ import annotations

import argparse
import math
import os
import select
import sys
import time

from .. import cli_support
from ..cli_support import Context, GcsError, Result, UsageError, fmt

NAME = "stick"
HELP = "the throttle stick from the keyboard (arrows / w s, space centre, q quit) or --throttle X --for S"
STEP = 0.1  # one key press moves the stick this much (of its travel)
RELEASE_Z = 32767  # MANUAL_CONTROL: INT16_MAX, the axis released
KEYS = {"\x1b[A": STEP, "w": STEP, "\x1b[B": -STEP, "s": -STEP}  # up / down arrows' escape sequences
STICK_MODES = ("ALT_HOLD", "LOITER")


def add_arguments(ap) -> None:
    ap.add_argument("--throttle", type=_fraction, default=None, help="a fixed stick, 0 (down) … 0.5 (centre) … 1 (up)")
    ap.add_argument(
        "--for",
        dest="for_s",
        type=cli_support.positive_float,
        default=5.0,
        help="with --throttle: hold it this many seconds of vehicle time (default 5)",
    )
    ap.add_argument("--rate", type=cli_support.positive_float, default=20.0, help="sticks per wall second (20)")
    ap.add_argument("--rc", action="store_true", help="send RC_CHANNELS_OVERRIDE channel 3 instead of MANUAL_CONTROL")
    ap.add_argument("--mode", choices=STICK_MODES, default=None, help="select this mode first")
    cli_support.add_vehicle_options(ap, timeout_s=30.0)
    cli_support.add_json_option(ap)


def _fraction(text: str) -> float:
    value = cli_support.finite_float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be between 0 and 1")
    return value


class _Stick:
    """Sends the stick (0 … 1) to the vehicle as MANUAL_CONTROL z or RC_CHANNELS_OVERRIDE channel 3."""

    def __init__(self, client, rc: bool) -> None:
        self.client, self.rc = client, rc
        self.sent = 0

    def send(self, stick: float | None) -> None:
        """``stick`` (None: release)."""
        c = self.client
        if self.rc:
            chans = [65535] * 8  # UINT16_MAX: the channel left alone
            chans[2] = 0 if stick is None else 1000 + round(stick * 1000)
            c.conn.mav.rc_channels_override_send(c.sysid, c.compid, *chans)
        else:
            c.conn.mav.manual_control_send(c.sysid, 0, 0, RELEASE_Z if stick is None else round(stick * 1000), 0, 0)
        self.sent += 1


def _fixed(ctx: Context, sender: _Stick, stick: float) -> None:
    """Stream ``stick`` for --for seconds of vehicle time (within --timeout of wall time)."""
    a, c = ctx.args, sender.client
    c.catch_up()
    start = c.vehicle_time()
    while not c.state.time_s - start >= a.for_s:
        if ctx.deadline.left() <= 0:
            raise GcsError(f"--for {a.for_s:g} s of vehicle time not reached within --timeout {a.timeout:g} s")
        sender.send(stick)
        c.pump(1.0 / a.rate)
        ctx.progress.show(_line(c, stick))


def _keyboard(ctx: Context, sender: _Stick) -> float:
    """Stream the stick the keys move until ``q`` (or Ctrl-C); returns the last stick."""
    import termios
    import tty

    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    stick, period_s = 0.5, 1.0 / ctx.args.rate
    ctx.err.write("stick: up/w raise, down/s lower, space centre, q quit\n")
    try:
        tty.setcbreak(fd)
        next_send = 0.0
        while True:
            ready, _, _ = select.select([fd], [], [], period_s)
            if ready:
                key = os.read(fd, 8).decode(errors="ignore")
                if key.startswith("q"):
                    return stick
                stick = 0.5 if key.startswith(" ") else min(max(stick + KEYS.get(key, 0.0), 0.0), 1.0)
            if time.monotonic() >= next_send:
                sender.send(stick)
                next_send = time.monotonic() + period_s
            sender.client.pump()
            ctx.progress.show(_line(sender.client, stick), force=bool(ready))
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def _line(c, stick: float) -> str:
    s = c.state
    return f"stick {stick:4.2f}  {s.mode:8s} alt {fmt(s.alt_m, '6.2f', 'm')}  climb {fmt(s.climb_mps, '+5.2f', 'm/s')}"


def run(ctx: Context) -> Result:
    a = ctx.args
    if a.throttle is None and not sys.stdin.isatty():
        raise UsageError("the keyboard stick needs a terminal: use --throttle X --for S")
    c = ctx.vehicle()
    if a.mode:
        c.set_mode(a.mode)
    c.catch_up()
    if c.state.mode not in STICK_MODES:
        ctx.err.write(f"stick: the vehicle is in {c.state.mode}: the stick moves it only in ALT_HOLD or LOITER\n")
    sender = _Stick(c, a.rc)
    t0, alt0 = c.vehicle_time(), c.state.alt_m  # the span is measured on the vehicle's time
    interrupted = False
    try:
        if a.throttle is None:
            stick = _keyboard(ctx, sender)
        else:
            stick = a.throttle
            _fixed(ctx, sender, stick)
    except KeyboardInterrupt:
        interrupted, stick = True, math.nan
    finally:
        sender.send(None)  # released: the vehicle holds, and no stick-loss failsafe follows
    ctx.progress.done()
    c.pump(0.1)
    span_s, alt1 = c.state.time_s - t0, c.state.alt_m
    climb = (alt1 - alt0) / span_s if span_s > 0 else math.nan
    data = {"stick": stick, "sent": sender.sent, "mode": c.state.mode, "vehicle_s": span_s, "start_alt_m": alt0,
            "end_alt_m": alt1, "mean_climb_mps": climb, "interrupted": interrupted}  # fmt: skip
    return Result(
        data,
        f"stick {fmt(stick, '.2f')} for {fmt(span_s, '.1f', 's')} of vehicle time ({sender.sent} sent, released): "
        f"{fmt(alt0, '.2f', 'm')} -> {fmt(alt1, '.2f', 'm')}, {fmt(climb, '+.2f', 'm/s')} on average in {c.state.mode}",
    )


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
