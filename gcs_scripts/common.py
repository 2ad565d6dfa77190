"""What every ``vtol-gcs`` command shares: options, the wall-clock budget, output, one-line errors, exit codes.

A command is a module with ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(ctx) -> Result``; :func:`main`
turns it into a program (``python -m gcs_scripts.<command>``) and :mod:`gcs_scripts.cli` gathers them all under
``vtol-gcs <command>``. Output is for people by default; with ``--json`` stdout carries exactly one JSON object,
success or failure. pymavlink prints some notices on stdout, so while a command runs stdout is redirected to
stderr and only the command's own output reaches the real stdout.

Exit codes: 0 success, 1 the command failed (refused, timed out, criteria not met), 2 bad usage,
3 no vehicle (nothing answered within ``--timeout``), 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

from . import STARTED_MONOTONIC
from .client import CommandError, NoVehicle, VehicleClient, VehicleError, WaitTimeout, mavlink

EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_NO_VEHICLE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
DEFAULT_URL = "udpin:127.0.0.1:14550"
URL_SCHEMES = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:")
IN_AIR_STATES = ("TAKEOFF", "IN_AIR", "LANDING")
CLOSE_MARGIN_S = 0.25
IMPORT_LOOKBACK_S = 5.0


class GcsError(Exception):
    """A failure with a one-line message for people, an exit code and optional JSON fields."""

    def __init__(self, message: str, code: int = EXIT_FAIL, **data: Any) -> None:
        super().__init__(message)
        self.code = code
        self.data = data


class Deadline:
    """The command's wall-clock budget (``--timeout``), counted from ``start`` (default: now)."""

    def __init__(self, seconds: float, start: float | None = None) -> None:
        self.seconds = seconds
        self.end = (time.monotonic() if start is None else start) + seconds

    def left(self) -> float:
        return max(0.0, self.end - time.monotonic())

    def check(self, what: str) -> None:
        if self.left() <= 0.0:
            raise GcsError(f"{what}: not done within --timeout {self.seconds:g} s (wall clock)")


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
def _host_port(url: str) -> tuple[str, int]:
    scheme, _, rest = url.partition(":")
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise GcsError(f"--url {url!r}: expected {scheme}:HOST:PORT", EXIT_USAGE)
    try:
        return host, int(port)
    except ValueError:
        raise GcsError(f"--url {url!r}: port {port!r} is not a number", EXIT_USAGE) from None


def _wait_tcp(url: str, deadline: Deadline) -> None:
    """Wait for the vehicle's TCP server (pymavlink would sleep a whole second between its own tries)."""
    addr = _host_port(url)
    last = "no answer"
    while True:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.settimeout(max(0.05, min(1.0, deadline.left())))
        try:
            s.connect(addr)
            return
        except OSError as exc:
            last = exc.strerror or str(exc)
        finally:
            s.close()
        if deadline.left() <= 0.2 + CLOSE_MARGIN_S:
            raise GcsError(
                f"no vehicle on {url} within --timeout {deadline.seconds:g} s: {last.lower()} (is vtol-sitl running?)",
                EXIT_NO_VEHICLE,
            )
        time.sleep(0.2)  # retry pacing of a connection attempt, not a synchronisation


def connect(url: str, deadline: Deadline) -> VehicleClient:
    """A :class:`VehicleClient` that has seen the vehicle's heartbeat, or :class:`GcsError` within the deadline."""
    if not url.startswith(URL_SCHEMES):
        raise GcsError(f"--url {url!r}: use udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT", EXIT_USAGE)
    _host_port(url)
    if url.startswith("tcp:"):
        _wait_tcp(url, deadline)
    try:
        # A little before the deadline, so that closing and reporting still fit inside it.
        client = VehicleClient(url, timeout_s=max(deadline.left() - CLOSE_MARGIN_S, 0.1))
    except NoVehicle as exc:
        raise GcsError(str(exc), EXIT_NO_VEHICLE) from None
    except OSError as exc:
        raise GcsError(f"cannot open {url}: {exc.strerror or exc}", EXIT_NO_VEHICLE) from None
    try:
        return client.connect()
    except NoVehicle:
        client.close()
        raise GcsError(
            f"no vehicle heartbeat on {url} within --timeout {deadline.seconds:g} s (is vtol-sitl running?)",
            EXIT_NO_VEHICLE,
        ) from None


def landed_state(client: VehicleClient, deadline: Deadline) -> str:
    """The vehicle's landed state (EXTENDED_SYS_STATE), waiting briefly for the first report; UNDEFINED if none."""
    if client.state.landed == "UNDEFINED":
        try:
            client.wait(
                lambda s: s.landed != "UNDEFINED", vehicle_s=3.0, what="landed state", wall_s=min(deadline.left(), 3.0)
            )
        except WaitTimeout:
            pass
    return client.state.landed


def in_the_air(client: VehicleClient, deadline: Deadline) -> bool:
    landed = landed_state(client, deadline)
    return landed in IN_AIR_STATES or (landed == "UNDEFINED" and client.state.armed)


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.replace("MAV_CMD_", "") if entry is not None else str(command)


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
    if isinstance(exc, GcsError):
        return str(exc), exc.code, exc.data
    if isinstance(exc, CommandError):
        what = "no COMMAND_ACK" if exc.result is None else f"{exc}".split(": ", 1)[-1]
        return (
            f"{command_name(exc.command)} refused: {what}",
            EXIT_FAIL,
            {"command_id": exc.command, "result": exc.result, "reason": exc.reason},
        )
    if isinstance(exc, WaitTimeout):
        return str(exc), EXIT_FAIL, {}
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
    """``python -m gcs_scripts.<command>``: parse, run, report."""
    ap = build_parser(module.NAME, module.HELP, module.add_arguments, prog=f"python -m gcs_scripts.{module.NAME}")
    args = parse(ap, argv, module.NAME)
    return execute(module.NAME, args, module.run)
