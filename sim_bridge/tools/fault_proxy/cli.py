"""``python -m sim_bridge.tools.fault_proxy``: run a :class:`~.proxy.FaultProxy` until SIGINT/SIGTERM, then
print its counters as one JSON line. Every error is one ``fault_proxy: error: ...`` line on stderr."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

from .pipeline import DIRECTION_CHOICES, Faults
from .proxy import FaultProxy


class _UsageError(Exception):
    pass


class _OneLineArgumentParser(argparse.ArgumentParser):
    """argparse prints usage plus the error; callers (and CI logs) want one greppable line."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise _UsageError(message)


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    try:
        port = int(port_text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad port in {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port out of range in {text!r}")
    return host, port


def _build_parser() -> argparse.ArgumentParser:
    parser = _OneLineArgumentParser(
        prog="python -m sim_bridge.tools.fault_proxy",
        description="UDP proxy that drops, duplicates, reorders, delays and corrupts datagrams.",
    )
    parser.add_argument(
        "--listen",
        type=_host_port,
        required=True,
        metavar="HOST:PORT",
        help="where peer A sends (port 0: pick a free one, printed at start)",
    )
    parser.add_argument("--target", type=_host_port, required=True, metavar="HOST:PORT", help="peer B")
    parser.add_argument("--drop", type=float, default=0.0, metavar="PCT", help="drop percentage")
    parser.add_argument("--dup", type=float, default=0.0, metavar="PCT", help="duplicate percentage")
    parser.add_argument("--reorder", type=float, default=0.0, metavar="PCT", help="adjacent-swap percentage")
    parser.add_argument("--delay-ms", type=float, default=0.0, help="fixed extra latency (ms)")
    parser.add_argument("--jitter-ms", type=float, default=0.0, help="extra uniform(0, J) latency (ms)")
    parser.add_argument("--corrupt", type=float, default=0.0, metavar="PCT", help="corrupt percentage")
    parser.add_argument("--direction", choices=DIRECTION_CHOICES, default="both")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def main(argv: list[str] | None = None) -> int:
    """Run until SIGINT/SIGTERM, then print the counters as one JSON line. Bad arguments: exit 2."""
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
        faults = Faults(
            drop_pct=args.drop,
            duplicate_pct=args.dup,
            reorder_pct=args.reorder,
            delay_ms=args.delay_ms,
            jitter_ms=args.jitter_ms,
            corrupt_pct=args.corrupt,
            direction=args.direction,
        )
        if args.target[1] == 0:
            raise ValueError("target port must be 1..65535")
        if args.seed < 0:
            raise ValueError("seed must be >= 0")
    except (_UsageError, ValueError) as exc:
        print(f"fault_proxy: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return int(exc.code or 0)

    stop_evt = threading.Event()
    previous_handlers = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous_handlers[signum] = signal.signal(signum, lambda _signum, _frame: stop_evt.set())
    proxy = FaultProxy(args.listen, args.target, faults, seed=args.seed)
    try:
        try:
            proxy.start()
        except OSError as exc:
            print(f"fault_proxy: error: cannot bind: {_one_line(exc)}", file=sys.stderr)
            return 1
        host, port = proxy.listen_addr
        print(f"fault_proxy: listening {host}:{port} -> {args.target[0]}:{args.target[1]}", flush=True)
        while not stop_evt.wait(0.2):
            if not proxy.is_running:
                break
    finally:
        for signum, handler in previous_handlers.items():
            signal.signal(signum, handler)
        stop_error = None
        try:
            proxy.stop()
        except (RuntimeError, TimeoutError) as exc:
            stop_error = exc
    if stop_error is not None:
        print(f"fault_proxy: error: {_one_line(stop_error.__cause__ or stop_error)}", file=sys.stderr)
        return 1
    print(json.dumps(proxy.stats(), sort_keys=True), flush=True)
    return 0
