"""The fault proxy's transport: :class:`FaultProxy`, two UDP sockets and a forwarding thread around the
per-direction pipelines (topology in the package docstring)."""

from __future__ import annotations

import heapq
import ipaddress
import selectors
import socket
import threading
import time

import numpy as np

from .pipeline import DIRECTIONS, DirectionPipeline, Faults

MAX_DATAGRAM_BYTES = 65535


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
            name: DirectionPipeline(name, np.random.default_rng([int(seed), index]))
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

    def _enqueue(self, pipe: DirectionPipeline, items: list[tuple[float, bytes]]) -> None:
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
