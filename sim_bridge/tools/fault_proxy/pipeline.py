"""The fault proxy's pure part: what to do to datagrams (:class:`Faults`) and one direction's fault logic.

No sockets and no clocks (time comes in as ``now_s``): the fault pattern is a function of (seed, datagram
sequence, faults) only.
"""

from __future__ import annotations

import math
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


class DirectionPipeline:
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
