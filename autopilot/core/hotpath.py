"""Two helpers for code that runs every tick, each the same result as the plain form it replaces, cheaper.

``new_record(cls, values)`` builds a per-tick NamedTuple from the tuple of all its fields, in order. A
NamedTuple's generated ``__new__`` is a Python function, and a class call through it costs more than the tick's
arithmetic around it; ``tuple.__new__`` builds the same immutable record directly. The caller passes every
field, defaults included (nothing checks the count, as ``cls._make`` would): only the records built every tick
use it, and tests/unit/test_tick_records.py holds each of them to its field count.

``clamp(x, lo, hi)`` is ``min(max(x, lo), hi)`` written out: the builtins keep their first argument unless a
later one compares strictly greater (smaller), and so does this, so NaN and signed zeros come out the same.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, TypeVar

__all__ = ["clamp", "new_record"]

if TYPE_CHECKING:
    _R = TypeVar("_R", bound=tuple)

    def new_record(cls: type[_R], values: tuple[Any, ...], /) -> _R: ...

else:
    new_record = tuple.__new__


def clamp(x: float, lo: float, hi: float) -> float:
    """``min(max(x, lo), hi)``, bit for bit."""
    x = lo if lo > x else x
    return hi if hi < x else x
