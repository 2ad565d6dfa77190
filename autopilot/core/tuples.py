"""``new_record(cls, values)``: a per-tick NamedTuple built from the tuple of all its fields, in order.

A NamedTuple's generated ``__new__`` is a Python function, and a class call that goes through it costs more than
the tick's arithmetic around it; ``tuple.__new__`` builds the same immutable record directly. The caller passes
every field, defaults included (nothing checks the count, as ``cls._make`` would): only the records built every
tick use it, and tests/unit/test_tick_records.py holds each of them to its field count.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, TypeVar

__all__ = ["new_record"]

if TYPE_CHECKING:
    _R = TypeVar("_R", bound=tuple)

    def new_record(cls: type[_R], values: tuple[Any, ...], /) -> _R: ...

else:
    new_record = tuple.__new__
