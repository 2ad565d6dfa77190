"""What every ``vtol-gcs`` command shares: options, the wall-clock budget, output, one-line errors, exit codes.

A command is a module of :mod:`gcs_scripts.commands` with ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(ctx) -> Result``; :func:`main` turns it into a program (``python -m gcs_scripts.commands.<command>``) and
:mod:`gcs_scripts.cli` gathers them all under ``vtol-gcs <command>``. Output is for people by default; with
``--json`` stdout carries exactly one JSON object, success or failure. pymavlink prints some notices on stdout,
so while a command runs stdout is redirected to stderr and only the command's own output reaches the real stdout.

A command that waits for a vehicle says so on stderr before it starts waiting (:func:`waiting`: what it waits for,
where, and that it gives up at ``--timeout``), also with ``--json``, whose promise is about stdout.

Exit codes: 0 success, 1 the command failed (refused, timed out, criteria not met), 2 bad usage,
3 no vehicle (nothing answered within ``--timeout``), 130 interrupted. This module alone maps failures to them
(:func:`describe_failure`): the client and the procedures raise their own errors, which carry what happened as
fields, and the one-line messages are worded here from those fields.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from . import STARTED_MONOTONIC
from .client import CommandError, Deadline, NoVehicle, VehicleClient, VehicleError
from .link import host_port
from .logread import FlightLog, LogError, read_tlog
from .ports import BASE_QGC_PORT
from .procedures import BadTarget
from .status import StatusTracker

EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_NO_VEHICLE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
DEFAULT_URL = f"udpin:127.0.0.1:{BASE_QGC_PORT}"
URL_SCHEMES = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:")
IMPORT_LOOKBACK_S = 5.0


class GcsError(Exception):
    """A failure with a one-line message for people, an exit code and optional JSON fields."""

    def __init__(self, message: str, code: int = EXIT_FAIL, **data: Any) -> None:
        super().__init__(message)
        self.code = code
        self.data = data


class UsageError(GcsError):
    """Bad usage: an option value the command cannot use (exit 2)."""

    def __init__(self, message: str, **data: Any) -> None:
        super().__init__(message, EXIT_USAGE, **data)


@dataclass
class Result:
    """A command's outcome: JSON fields, the text for people, and whether it succeeded."""

    data: dict[str, Any] = field(default_factory=dict)
    text: str = ""
    ok: bool = True
    code: int = EXIT_OK
    error: str = ""


class Progress:
    """A live status line on stderr: rewritten in place on a terminal, a line per second otherwise."""

    def __init__(self, stream: TextIO, enabled: bool = True) -> None:
        self.stream = stream
        self.enabled = enabled
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.min_interval_s = 0.1 if self.tty else 1.0
        self._last_wall = -math.inf
        self._width = 0
        self._pending = False

    def show(self, text: str, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last_wall < self.min_interval_s:
            return
        self._last_wall = now
        if self.tty:
            self.stream.write("\r" + text.ljust(self._width))
            self._width = len(text)
            self._pending = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def done(self) -> None:
        """End the live line so that what follows starts on a fresh line."""
        if self.enabled and self.tty and self._pending:
            self.stream.write("\n")
            self.stream.flush()
        self._pending = False
        self._width = 0


class Context:
    """What ``run`` gets: parsed args, the deadline, the output streams and a lazily connected vehicle."""

    def __init__(self, name: str, args: argparse.Namespace, out: TextIO, err: TextIO) -> None:
        self.name = name
        self.args = args
        self.json = bool(getattr(args, "json", False))
        self.out = out
        self.err = err
        # Counted from the program's start (imports included), so "exits within --timeout" holds for the process;
        # from now when the tools were imported long before (a command run in-process by a long-lived caller).
        now = time.monotonic()
        start = STARTED_MONOTONIC if now - STARTED_MONOTONIC <= IMPORT_LOOKBACK_S else now
        self.deadline = Deadline(getattr(args, "timeout", None) or 3600.0, start=start)
        self.progress = Progress(err, enabled=not self.json)
        self._client: VehicleClient | None = None

    def vehicle(self) -> VehicleClient:
        if self._client is None:
            check_url(self.args.url)
            waiting(self, f"a vehicle heartbeat on {self.args.url}")
            self._client = connect(self.args.url, self.deadline)
        return self._client

    def close(self) -> None:
        self.progress.done()
        if self._client is not None:
            self._client.close()
            self._client = None


def add_hold_options(ap: argparse.ArgumentParser) -> None:
    """--tol, --hold, --truth: what "held" means for takeoff and goto."""
    ap.add_argument("--tol", type=positive_float, default=0.3, help="hold band, ± m (default 0.3)")
    ap.add_argument(
        "--hold", type=finite_float, default=3.0, help="seconds of vehicle time inside the band (default 3)"
    )
    ap.add_argument(
        "--truth", action="store_true", help="SITL only: the simulator's true altitude must be inside the band too"
    )


def add_vehicle_options(ap: argparse.ArgumentParser, timeout_s: float) -> None:
    ap.add_argument(
        "--url",
        default=DEFAULT_URL,
        help=f"MAVLink link to the vehicle: udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT (default {DEFAULT_URL})",
    )
    ap.add_argument(
        "--timeout",
        type=positive_float,
        default=timeout_s,
        help=f"give up after this many wall-clock seconds, connecting included (default {timeout_s:g})",
    )


def add_json_option(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout instead of text")


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive number")
    return value


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r}: must be finite")
    return value


# -- connecting -------------------------------------------------------------------------------------------
def waiting(ctx: Context, what: str) -> None:
    """Say on stderr, as a wait starts, what the command waits for and where, and when it gives up."""
    ctx.progress.done()
    ctx.err.write(f"vtol-gcs {ctx.name}: waiting for {what} (gives up at --timeout {ctx.deadline.seconds:g} s) ...\n")
    ctx.err.flush()


def check_url(url: str) -> None:
    """A ``--url`` the tools can use (``SCHEME:HOST:PORT``), or :class:`UsageError`."""
    if not url.startswith(URL_SCHEMES):
        raise UsageError(f"--url {url!r}: use udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT")
    try:
        host_port(url)
    except ValueError as exc:
        raise UsageError(f"--url {url!r}: {exc}") from None


def connect(url: str, deadline: Deadline) -> VehicleClient:
    """A :class:`VehicleClient` that has seen the vehicle's heartbeat, or :class:`NoVehicle` within the deadline."""
    check_url(url)
    client = VehicleClient(url, deadline=deadline)
    try:
        return client.connect()
    except BaseException:
        client.close()
        raise


def fly(ctx: Context, procedure: Callable[..., dict], label: str, *args: Any, **kwargs: Any) -> dict:
    """``procedure(client, *args, **kwargs)`` (one of :mod:`gcs_scripts.procedures`) on the connected vehicle, with
    the live status line, ``label`` first, while it runs."""
    client = ctx.vehicle()
    tracker = StatusTracker(client)
    data = procedure(client, *args, on_message=lambda _m: ctx.progress.show(tracker.line(label)), **kwargs)
    ctx.progress.done()
    return data


def held_text(args: argparse.Namespace, data: dict, after: str) -> str:
    """How a ``--alt`` target was held (takeoff, goto), for people."""
    return (
        f"held {fmt(data['alt_m'], '.2f', 'm')} (±{args.tol:g} m for {args.hold:g} s) "
        f"{fmt(data['reached_after_s'], '.1f', 's')} after {after} (vehicle time)"
    )


def read_tlog_or_fail(path: str | Path) -> FlightLog:
    """``read_tlog`` for a command (``read_bin`` for a DataFlash ``.bin``): an unreadable log is a GcsError with its
    one-line message."""
    from .binread import read_bin

    try:
        return read_bin(path) if Path(path).suffix.lower() == ".bin" else read_tlog(path)
    except LogError as exc:
        raise GcsError(str(exc)) from None


def jsonable(value: Any) -> Any:
    """NaN and infinities become null (JSON has no NaN); tuples become lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return jsonable(value.item())
    return value


def fmt(value: Any, spec: str = ".2f", unit: str = "") -> str:
    """A number for people: NaN/None as a dash."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:{spec}}" + (f" {unit}" if unit else "")


# -- running a command --------------------------------------------------------------------------------------
def describe_failure(exc: BaseException) -> tuple[str, int, dict]:
    """The one-line message, the exit code and the JSON fields of a failure: a command's own :class:`GcsError`
    says its code; :class:`NoVehicle` is 3, a target a procedure will not fly is bad usage (2), any other
    client or procedure error is 1, an interrupt 130, and anything else 1."""
    if isinstance(exc, GcsError):
        return str(exc), exc.code, exc.data
    if isinstance(exc, NoVehicle):
        return _no_vehicle(exc), EXIT_NO_VEHICLE, {}
    if isinstance(exc, BadTarget):
        return f"--alt {exc.alt_m:g}: {exc.RULE}", EXIT_USAGE, {}
    if isinstance(exc, CommandError):
        what = exc.result_name if exc.result is None else exc.outcome
        return (
            f"{exc.command_name} refused: {what}",
            EXIT_FAIL,
            {"command_id": exc.command, "result": exc.result, "reason": exc.reason},
        )
    if isinstance(exc, VehicleError):
        return str(exc), EXIT_FAIL, {}
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", EXIT_INTERRUPTED, {}
    if isinstance(exc, ConnectionError):
        return f"link to the vehicle lost: {(exc.strerror or str(exc)).lower()}", EXIT_FAIL, {}
    if isinstance(exc, OSError):
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        return f"{exc.strerror or exc}{where}", EXIT_FAIL, {}
    return f"{type(exc).__name__}: {exc}", EXIT_FAIL, {}


def _no_vehicle(exc: NoVehicle) -> str:
    """Worded for the command line: the budget the client gave up at is ``--timeout``."""
    if exc.waiting_for == "link":
        return (
            f"no vehicle on {exc.url} within --timeout {exc.budget_s:g} s: {exc.cause.lower()} (is vtol-sitl running?)"
        )
    if exc.waiting_for == "heartbeat":
        return f"no vehicle heartbeat on {exc.url} within --timeout {exc.budget_s:g} s (is vtol-sitl running?)"
    return str(exc)


def execute(
    name: str,
    args: argparse.Namespace,
    run: Callable[[Context], Result],
    out: TextIO | None = None,
    err: TextIO | None = None,
) -> int:
    out = out or sys.stdout
    err = err or sys.stderr
    ctx = Context(name, args, out, err)
    try:
        with contextlib.redirect_stdout(err):
            try:
                result = run(ctx)
            except (Exception, KeyboardInterrupt) as exc:  # every failure becomes one line and an exit code
                message, code, data = describe_failure(exc)
                result = Result(data, ok=False, code=code, error=message)
            finally:
                ctx.close()
    except KeyboardInterrupt:
        result = Result(ok=False, code=EXIT_INTERRUPTED, error="interrupted")
    if not result.ok and result.code == EXIT_OK:
        result.code = EXIT_FAIL
    if result.error:
        err.write(f"vtol-gcs {name}: {result.error}\n")
        err.flush()
    if ctx.json:
        obj = {"command": name, "ok": result.ok, **jsonable(result.data)}
        if result.error:
            obj["error"] = result.error
        obj["exit_code"] = result.code
        out.write(json.dumps(obj) + "\n")
    elif result.text:
        out.write(result.text.rstrip("\n") + "\n")
    out.flush()
    return result.code


class Parser(argparse.ArgumentParser):
    """argparse that keeps the ``--json`` promise for usage errors too: one JSON object on stdout, exit 2."""

    json_errors = False
    command = ""

    def error(self, message: str):
        if Parser.json_errors:
            self.print_usage(sys.stderr)
            sys.stderr.write(f"{self.prog}: error: {message}\n")
            obj = {"command": Parser.command or self.prog, "ok": False, "error": message, "exit_code": EXIT_USAGE}
            sys.stdout.write(json.dumps(obj) + "\n")
            sys.stdout.flush()
            sys.exit(EXIT_USAGE)
        super().error(message)


def parse(ap: argparse.ArgumentParser, argv: list[str] | None, command: str = "") -> argparse.Namespace:
    argv = list(sys.argv[1:] if argv is None else argv)
    Parser.json_errors = "--json" in argv
    Parser.command = command or next((a for a in argv if not a.startswith("-")), "")
    return ap.parse_args(argv)


def build_parser(
    name: str, help_text: str, add_arguments: Callable, prog: str | None = None
) -> argparse.ArgumentParser:
    ap = Parser(prog=prog or f"vtol-gcs {name}", description=help_text)
    add_arguments(ap)
    return ap


def main(module, argv: list[str] | None = None) -> int:
    """``python -m gcs_scripts.commands.<command>``: parse, run, report."""
    prog = f"python -m gcs_scripts.commands.{module.NAME}"
    ap = build_parser(module.NAME, module.HELP, module.add_arguments, prog=prog)
    args = parse(ap, argv, module.NAME)
    return execute(module.NAME, args, module.run)
