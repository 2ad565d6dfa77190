"""SpinWait: polls until something is ready or the budget runs out, and backs off from a peer that keeps it waiting."""

import pytest

from autopilot.wire.spin import SPIN_BACKOFF, SPIN_MISSES, SpinWait

pytestmark = pytest.mark.unit


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        self.t += 1e-5  # each reading: 10 µs
        return self.t


def test_returns_what_the_poll_found():
    polls = iter([[], [], ["frame"]])
    spin = SpinWait(1e-3, Clock())
    assert spin.wait(lambda: next(polls)) == ["frame"]


def test_backs_off_after_timeouts_in_a_row_and_comes_back():
    calls = []

    def never():
        calls.append(1)
        return []

    spin = SpinWait(1e-4, Clock())
    for _ in range(SPIN_MISSES):
        assert not spin.wait(never)
    polled = len(calls)
    assert polled >= SPIN_MISSES
    for _ in range(SPIN_BACKOFF):
        assert spin.wait(never) is None  # backing off: no polling at all
    assert len(calls) == polled
    assert not spin.wait(never) and len(calls) > polled  # spinning again


def test_a_success_resets_the_miss_count_and_zero_budget_never_polls():
    spin = SpinWait(1e-4, Clock())
    for _ in range(SPIN_MISSES - 1):
        spin.wait(lambda: [])
    assert spin.wait(lambda: [1]) == [1]
    for _ in range(SPIN_MISSES - 1):
        spin.wait(lambda: [])
    assert spin.wait(lambda: [2]) == [2]  # not backing off: the success reset the count
    assert SpinWait(0.0, Clock()).wait(lambda: pytest.fail("polled")) is None
