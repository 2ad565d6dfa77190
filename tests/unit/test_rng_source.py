"""The rangefinder as a source of the fused filter (autopilot.core.alt_sources), fed readings directly: a stuck one
(the same reading over a second, in the air) is dropped and comes back once its readings move and pass; a sample
right after a rejection is only tested."""

import pytest

from autopilot.core.alt_sources import AltSources
from autopilot.core.events import Events
from autopilot.core.fusion import AltitudeKF3
from autopilot.core.model import VehicleModel
from autopilot.core.params import ParamSet
from autopilot.core.records import CoreInputs, RangeReading

pytestmark = pytest.mark.unit

STUCK_TEXT = "EKF: rangefinder stuck: the same reading for 1 s"
CLEAR_M = 0.1  # ALT_RNG_GNDCLR's default: a reading of 5.1 m is an altitude of 5 m


class Feed:
    """A filter held at 5 m and the rangefinder's source bookkeeping, fed one reading at a time."""

    def __init__(self) -> None:
        self.events = Events()
        self.sources = AltSources(self.events, ParamSet({"ALT_SRC_RNG": 1}))
        self.kf = AltitudeKF3(VehicleModel())
        self.kf.reset(5.0)
        self.t = 0.0

    def read(self, distance_m: float, every_s: float, on_ground: bool = False):
        self.t += every_s
        rng = RangeReading(distance_m, 0.05, 8.0)
        self.sources.fuse(self.kf, CoreInputs(self.t, rng=rng), 0.01, None, on_ground)
        return self.sources.status.rng

    def texts(self) -> list[str]:
        return [text for _sev, text in self.events.drain()]


def test_the_same_reading_for_a_second_in_the_air_is_a_stuck_rangefinder_and_it_comes_back():
    f = Feed()
    for _ in range(19):  # 0.95 s of one reading at 20 Hz: not yet
        st = f.read(5.1, 0.05)
    assert st.healthy and STUCK_TEXT not in f.texts()
    for _ in range(21):
        st = f.read(5.1, 0.05)
    assert not st.healthy and f.texts() == [STUCK_TEXT]  # said once
    fused = st.fused
    for i in range(25):  # moving again, inside the gate: tested for RECOVER_S, then fused
        st = f.read(5.1 + (0.01 if i % 2 else -0.01), 0.05)
    assert st.healthy and f.texts() == ["EKF: rangefinder restored"] and st.fused > fused


@pytest.mark.parametrize(("every_s", "n", "on_ground"), [(0.005, 150, False), (0.05, 100, True)])
def test_repeats_faster_than_a_second_or_on_the_ground_are_not_stuck(every_s, n, on_ground):
    """A sensor sent faster than it measures repeats itself; a still vehicle on the ground reads the same."""
    f = Feed()
    for _ in range(n):
        st = f.read(CLEAR_M if on_ground else 5.1, every_s, on_ground)
    assert st.healthy or on_ground  # on the ground the filter is not at the reading: only the text matters
    assert STUCK_TEXT not in f.texts()


def test_a_pass_right_after_a_rejection_is_only_tested():
    f = Feed()
    f.read(5.1, 0.05)
    st = f.read(7.0, 0.05)  # 1.9 m off: rejected
    assert st.rejected == 1
    alt, fused = f.kf.x0, st.fused
    st = f.read(5.14, 0.05)  # inside the gate, after a rejection: tested, not fused
    assert st.test_ratio <= 1.0 and st.fused == fused and f.kf.x0 == alt
    st = f.read(5.14, 0.05)  # a second pass in a row: fused
    assert st.fused == fused + 1 and f.kf.x0 > alt
