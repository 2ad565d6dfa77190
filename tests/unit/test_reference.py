import numpy as np
import pytest

from autopilot.core.reference import ReferenceGenerator, ReferenceLimits

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("target", [10.0, -8.0, 0.3])
def test_reference_reaches_target_within_limits_without_overshoot(target):
    lim = ReferenceLimits(2.5, 1.5, 2.5)
    ref = ReferenceGenerator(lim)
    ref.reset(0.0)
    ref.set_target(target)
    alts, climbs, accels = [], [], []
    for _ in range(3000):
        sp = ref.update(0.01)
        alts.append(sp.alt_m)
        climbs.append(sp.climb_mps)
        accels.append(sp.accel_mps2)
    alts = np.array(alts)
    assert alts[-1] == pytest.approx(target)
    assert np.max(climbs) <= lim.climb_max_mps + 1e-9
    assert np.min(climbs) >= -lim.sink_max_mps - 1e-9
    assert np.max(np.abs(accels)) <= lim.accel_max_mps2 + 1e-9
    over = (alts - target) * np.sign(target)
    assert np.max(over) <= 1e-6
    assert ref.done


def test_disabled_reference_is_the_raw_step():
    ref = ReferenceGenerator(enabled=False)
    ref.reset(0.0)
    ref.set_target(10.0)
    sp = ref.update(0.01)
    assert (sp.alt_m, sp.climb_mps, sp.accel_mps2) == (10.0, 0.0, 0.0)
