"""Fault-injection UDP proxy for tests: drop, duplicate, reorder, delay and corrupt datagrams.

It sits between two of our processes (autopilot ⇄ sim on the sim link, autopilot ⇄ ground station on
a GCS link) so tests can check lockstep resends, duplicate handling, link-loss failsafes and MAVLink
CRC rejection against a real transport, without either peer knowing it is there.

Topology::

    peer A ──▶ listen socket ──(faults a_to_b)──▶ relay socket ──▶ target (peer B)
    peer A ◀── listen socket ◀──(faults b_to_a)── relay socket ◀── peer B

Peer A sends to the listen address; the proxy forwards from its own relay socket to the fixed target;
whatever arrives on the relay socket is forwarded to A's most recent source address (the same
"reply to the latest sender" rule our sim link uses, so a restarted peer is picked up).

All randomness comes from numpy Generators seeded from ``seed`` (one stream per direction, so the
fault pattern of one direction does not depend on how traffic of the other interleaves with it):
the same datagram sequence under the same faults gives the same result.

CLI::

    python -m sim_bridge.fault_proxy --listen 127.0.0.1:14600 --target 127.0.0.1:14550 \\
        --drop 10 --dup 5 --reorder 5 --delay-ms 20 --corrupt 1 --seed 3
"""

from __future__ import annotations

import argparse
import heapq
import ipaddress
import json
import math
import selectors
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

DIRECTIONS = ("a_to_b", "b_to_a")
DIRECTION_CHOICES = ("both", *DIRECTIONS)
# "pending" is a gauge (datagrams queued or held right now); the rest only ever count up.
COUNTER_NAMES = (
    "received",
    "forwarded",
    "dropped",
    "duplicated",
    "reordered",
    "corrupted",
    "overflowed",
    "unroutable",
    "socket_errors",
    "pending",
)
MAX_DATAGRAM_BYTES = 65535


@dataclass(frozen=True)
class Faults:
    """What to do to datagrams, applied in this order: drop, corrupt, duplicate, reorder, delay.

    Percentages are per datagram, 0..100. ``reorder_pct`` holds a datagram back and sends it right
    after the next one of the same direction (an adjacent swap); a held datagram that gets no
    follower within ``reorder_timeout_ms`` is released on its own, so a quiet link never strands it.
    ``delay_ms`` is a fixed extra latency and ``jitter_ms`` adds uniform(0, jitter_ms) on top, so
    ``delay_ms`` stays a guaranteed lower bound (jitter may reorder datagrams as a real link would).
    ``corrupt_pct`` flips 1..3 random bytes (length kept), which MAVLink must reject by CRC.
    ``direction`` limits the faults to one way; the other way is forwarded untouched.
    """

    drop_pct: float = 0.0
    duplicate_pct: float = 0.0
    reorder_pct: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    corrupt_pct: float = 0.0
    direction: str = "both"
    reorder_timeout_ms: float = 200.0

    def __post_init__(self) -> None:
        for name in ("drop_pct", "duplicate_pct", "reorder_pct", "corrupt_pct"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value <= 100.0):
                raise ValueError(f"{name} must be within 0..100, got {value!r}")
        for name in ("delay_ms", "jitter_ms"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value < math.inf):
                raise ValueError(f"{name} must be a finite value >= 0, got {value!r}")
        if not (isinstance(self.reorder_timeout_ms, (int, float)) and 0.0 < self.reorder_timeout_ms < math.inf):
            raise ValueError(f"reorder_timeout_ms must be finite and > 0, got {self.reorder_timeout_ms!r}")
        if self.direction not in DIRECTION_CHOICES:
            raise ValueError(f"direction must be one of {', '.join(DIRECTION_CHOICES)}, got {self.direction!r}")

    def applies_to(self, direction: str) -> bool:
        return self.direction == "both" or self.direction == direction


class _DirectionPipeline:
    """The fault logic of one direction, free of sockets and clocks (time comes in as ``now_s``).

    Keeping it pure makes the fault pattern a function of (seed, datagram sequence, faults) only.
    The owner serialises calls and holds the lock that guards ``counters``.
    """

    def __init__(self, name: str, rng: np.random.Generator) -> None:
        self.name = name
        self.counters = dict.fromkeys(COUNTER_NAMES, 0)
        self._rng = rng
        self._held: tuple[bytes, int] | None = None  # (payload, copies)
        self._held_until_s = 0.0

    @property
    def hold_deadline_s(self) -> float | None:
        return self._held_until_s if self._held is not None else None

    def ingest(self, payload: bytes, now_s: float, faults: Faults) -> list[tuple[float, bytes]]:
        """One datagram in; the (due time, payload) pairs to send, in send order."""
        self.counters["received"] += 1
        copies, delay_s = 1, 0.0
        if faults.applies_to(self.name):
            # A fixed number of draws per datagram keeps the stream aligned with the datagram index.
            u_drop, u_corrupt, u_dup, u_reorder, u_jitter = self._rng.random(5)
            if u_drop < faults.drop_pct / 100.0:
                self.counters["dropped"] += 1
                return []
            if u_corrupt < faults.corrupt_pct / 100.0 and payload:
                payload = self._corrupt(payload)
                self.counters["corrupted"] += 1
            if u_dup < faults.duplicate_pct / 100.0:
                copies = 2
                self.counters["duplicated"] += 1
            delay_s = (faults.delay_ms + u_jitter * faults.jitter_ms) / 1000.0
            if self._held is None and u_reorder < faults.reorder_pct / 100.0:
                self._held = (payload, copies)
                self._held_until_s = now_s + faults.reorder_timeout_ms / 1000.0
                self.counters["pending"] += copies
                return []
        due_s = now_s + delay_s
        out = [(due_s, payload)] * copies
        self.counters["pending"] += copies
        if self._held is not None:
            # The held one goes right behind its follower; its due time is later than its own
            # arrival + delay_ms, so the delay lower bound still holds.
            held_payload, held_copies = self._held
            self._held = None
            out += [(due_s, held_payload)] * held_copies
            self.counters["reordered"] += 1
        return out

    def expire(self, now_s: float, faults: Faults) -> list[tuple[float, bytes]]:
        """Release a held datagram whose follower never came (not counted as reordered)."""
        if self._held is None or now_s < self._held_until_s:
            return []
        payload, copies = self._held
        self._held = None
        delay_s = faults.delay_ms / 1000.0 if faults.applies_to(self.name) else 0.0
        return [(now_s + delay_s, payload)] * copies

    def _corrupt(self, payload: bytes) -> bytes:
        data = bytearray(payload)
        n_bytes = min(int(self._rng.integers(1, 4)), len(data))
        for index in self._rng.choice(len(data), size=n_bytes, replace=False):
            data[int(index)] ^= int(self._rng.integers(1, 256))  # non-zero mask: the byte really changes
        return bytes(data)


class FaultProxy:
    """A UDP proxy with live-switchable faults, run on a daemon thread.

    ``max_queued`` caps datagrams waiting for their due time (both directions together) so a long
    delay under heavy traffic cannot grow memory without bound; excess is dropped and counted as
    ``overflowed``.
    """

    _MAX_IDLE_S = 0.1  # upper bound on a select() wait, a backstop to the wake-up socket
    _MAX_BURST = 256  # datagrams read per socket per wake-up, so neither direction starves the other

    def __init__(
        self,
        listen: tuple[str, int],
        target: tuple[str, int],
        faults: Faults,
        seed: int = 0,
        max_queued: int = 10000,
    ) -> None:
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        if max_queued < 1:
            raise ValueError(f"max_queued must be >= 1, got {max_queued!r}")
        self._listen = (str(listen[0]), int(listen[1]))
        self._target = (str(target[0]), int(target[1]))
        self._faults = faults
        self._max_queued = int(max_queued)
        self._pipelines = {
            name: _DirectionPipeline(name, np.random.default_rng([int(seed), index]))
            for index, name in enumerate(DIRECTIONS)
        }
        self._lock = threading.Lock()
        self._queue: list[tuple[float, int, str, bytes]] = []  # heap of (due_s, seq, direction, payload)
        self._seq = 0
        self._peer_a: tuple[str, int] | None = None
        self._target_resolved: tuple[str, int] | None = None
        self._sock_a: socket.socket | None = None
        self._sock_b: socket.socket | None = None
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None
        self._listen_bound: tuple[str, int] | None = None
        self._stop_evt = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = False
        self._error: BaseException | None = None

    # ---------------------------------------------------------------- public API

    def start(self) -> FaultProxy:
        """Bind both sockets and start forwarding. One-shot: a stopped proxy is not restarted."""
        if self._started:
            raise RuntimeError("FaultProxy already started")
        self._started = True
        try:
            infos = socket.getaddrinfo(self._target[0], self._target[1], socket.AF_INET, socket.SOCK_DGRAM)
            self._target_resolved = infos[0][4][:2]
            # Loopback targets get a loopback relay socket: tests never expose a port beyond the host.
            relay_host = "127.0.0.1" if ipaddress.ip_address(self._target_resolved[0]).is_loopback else "0.0.0.0"
            self._sock_a = self._make_socket(self._listen)
            self._sock_b = self._make_socket((relay_host, 0))
            self._listen_bound = tuple(self._sock_a.getsockname()[:2])
            self._wake_r, self._wake_w = socket.socketpair()
            self._wake_r.setblocking(False)
            self._wake_w.setblocking(False)
        except BaseException:
            self._close_sockets()
            raise
        self._thread = threading.Thread(target=self._run, name=f"fault-proxy-{self.listen_addr[1]}", daemon=True)
        self._thread.start()
        return self

    @property
    def listen_addr(self) -> tuple[str, int]:
        """The bound listen address (the real port when 0 was asked for); still known after stop()."""
        if self._listen_bound is None:
            raise RuntimeError("FaultProxy not started")
        return self._listen_bound

    @property
    def target_addr(self) -> tuple[str, int]:
        return self._target

    @property
    def is_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def faults(self) -> Faults:
        return self._faults

    def set_faults(self, faults: Faults) -> None:
        """Switch faults live; applies from the next datagram (already queued ones keep their fate)."""
        if not isinstance(faults, Faults):
            raise TypeError(f"expected Faults, got {type(faults).__name__}")
        self._faults = faults  # one attribute store: atomic, the thread reads it once per datagram

    def stats(self) -> dict:
        """``{"a_to_b": {counter: n}, "b_to_a": {...}}``, a consistent snapshot (copy)."""
        with self._lock:
            return {name: dict(pipe.counters) for name, pipe in self._pipelines.items()}

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the thread, drop whatever is still queued, close the sockets. Idempotent."""
        self._stop_evt.set()
        if self._wake_w is not None:
            try:
                self._wake_w.send(b"\0")
            except OSError:
                pass  # buffer full or already closed: the select timeout still bounds the wait
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                raise TimeoutError(f"fault proxy thread did not stop within {timeout_s} s")
        self._close_sockets()
        if self._error is not None:
            error, self._error = self._error, None
            raise RuntimeError("fault proxy thread failed") from error

    def __enter__(self) -> FaultProxy:
        if not self._started:
            self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    # ---------------------------------------------------------------- internals

    @staticmethod
    def _make_socket(addr: tuple[str, int]) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            try:
                # Headroom for bursts while the thread waits for the GIL; best effort, the kernel caps it.
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            except OSError:
                pass
            sock.bind(addr)
            sock.setblocking(False)
        except BaseException:
            sock.close()
            raise
        return sock

    def _close_sockets(self) -> None:
        for name in ("_sock_a", "_sock_b", "_wake_r", "_wake_w"):
            sock = getattr(self, name)
            if sock is not None:
                sock.close()

    def _run(self) -> None:
        selector = selectors.DefaultSelector()
        try:
            selector.register(self._sock_a, selectors.EVENT_READ, "a_to_b")
            selector.register(self._sock_b, selectors.EVENT_READ, "b_to_a")
            selector.register(self._wake_r, selectors.EVENT_READ, None)
            while not self._stop_evt.is_set():
                for key, _events in selector.select(self._wait_s(time.monotonic())):
                    if key.data is None:
                        self._drain_wake()
                    else:
                        self._receive_burst(key.fileobj, key.data)
                self._release_due(time.monotonic())
        except BaseException as exc:  # surfaced by stop(); a dead proxy must not look healthy
            self._error = exc
        finally:
            selector.close()

    def _wait_s(self, now_s: float) -> float:
        wait_s = self._MAX_IDLE_S
        with self._lock:
            if self._queue:
                wait_s = min(wait_s, self._queue[0][0] - now_s)
            for pipe in self._pipelines.values():
                deadline_s = pipe.hold_deadline_s
                if deadline_s is not None:
                    wait_s = min(wait_s, deadline_s - now_s)
        return max(wait_s, 0.0)

    def _drain_wake(self) -> None:
        try:
            while self._wake_r.recv(64):
                pass
        except (BlockingIOError, InterruptedError):
            pass

    def _receive_burst(self, sock: socket.socket, direction: str) -> None:
        for _ in range(self._MAX_BURST):
            try:
                payload, source = sock.recvfrom(MAX_DATAGRAM_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                # e.g. ICMP port-unreachable reported as ECONNREFUSED/ECONNRESET: the link goes on.
                with self._lock:
                    self._pipelines[direction].counters["socket_errors"] += 1
                continue
            faults = self._faults
            now_s = time.monotonic()
            with self._lock:
                if direction == "a_to_b":
                    self._peer_a = source[:2]
                pipe = self._pipelines[direction]
                self._enqueue(pipe, pipe.ingest(payload, now_s, faults))

    def _enqueue(self, pipe: _DirectionPipeline, items: list[tuple[float, bytes]]) -> None:
        """Push scheduled datagrams, dropping past the cap. Caller holds the lock."""
        for due_s, payload in items:
            if len(self._queue) >= self._max_queued:
                pipe.counters["overflowed"] += 1
                pipe.counters["pending"] -= 1
                continue
            heapq.heappush(self._queue, (due_s, self._seq, pipe.name, payload))
            self._seq += 1

    def _release_due(self, now_s: float) -> None:
        faults = self._faults
        with self._lock:
            for pipe in self._pipelines.values():
                self._enqueue(pipe, pipe.expire(now_s, faults))
            due = []
            while self._queue and self._queue[0][0] <= now_s:
                due.append(heapq.heappop(self._queue))
            peer_a = self._peer_a
        for _due_s, _seq, direction, payload in due:
            self._send(direction, payload, peer_a)

    def _send(self, direction: str, payload: bytes, peer_a: tuple[str, int] | None) -> None:
        outcome = "forwarded"
        if direction == "a_to_b":
            sock, dest = self._sock_b, self._target_resolved
        else:
            sock, dest = self._sock_a, peer_a
        if dest is None:
            outcome = "unroutable"  # B spoke before A ever did: nobody to deliver to
        else:
            try:
                sock.sendto(payload, dest)
            except OSError:
                outcome = "socket_errors"  # full buffer or unreachable peer: a lost datagram, not a crash
        with self._lock:
            counters = self._pipelines[direction].counters
            counters["pending"] -= 1
            counters[outcome] += 1


# -------------------------------------------------------------------- CLI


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
        prog="python -m sim_bridge.fault_proxy",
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


if __name__ == "__main__":
    sys.exit(main())
