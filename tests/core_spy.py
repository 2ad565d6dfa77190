"""A flight core seen through a stand-in, for tests that replace one of its methods: a compiled core's methods
cannot be replaced on it (a compiled class has no instance ``__dict__``), so the test replaces them on the stand-in
it hands to the code under test; everything it does not replace is the core's own."""

from __future__ import annotations

from typing import Any


class CoreSpy:
    def __init__(self, core: Any) -> None:
        self.core = core

    def __getattr__(self, name: str) -> Any:
        return getattr(self.core, name)
