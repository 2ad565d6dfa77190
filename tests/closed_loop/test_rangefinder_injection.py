"""The rangefinder's injected failures flown in process as tests/sitl/test_fusion_injection.py flies them: the sim's
default sensors and its own injection code, a hover at 5 m fused on the rangefinder, OFF, STUCK and GARBAGE for 7 s
each with 3 s between. In SITL the injection's tick follows the wall clock; the shifts here are two of those that
let the vehicle drift 0.7-0.9 m while the rangefinder was stuck, and, with the filter's altitude then off, on
1.2-1.5 m through the garbage that followed (docs/sensors-failsafes.md)."""

import numpy as np
import pytest

from autopilot.core.params import ParamSet
from sim_bridge.batch.sim_loop import Injection, SimLoop
from sim_bridge.sim.cli import build_parser
from sim_bridge.sim.config import SimConfig

pytestmark = pytest.mark.closed_loop

TARGET_M = 5.0
FAIL_S = 7.0
FIRST_S = 21.77  # the SITL test's first injection, as the sim logged it


def flight(shift_s: float):
    """The three failures from FIRST_S + ``shift_s``: the truth's worst distance from the target in each window, and
    the events of each (from its start to the next one's)."""
    cfg = SimConfig.from_args(build_parser().parse_args(["--gps-noise-m", "0.3", "--gps-tau-s", "2"]))
    t0 = FIRST_S + shift_s
    starts = {"off": t0, "stuck": t0 + 10.0, "garbage": t0 + 20.0}
    inj = [Injection(at, "rng", kind) for kind, at in starts.items()]
    inj += [Injection(at + FAIL_S, "rng", "ok") for at in starts.values()]
    loop = SimLoop(cfg, ParamSet({"SIM_FAIL_EN": 1, "ALT_GPS_NOISE": 0.3, "ALT_SRC_RNG": 1}), 1, tuple(inj))
    loop.arm_and_takeoff(TARGET_M)
    texts = {kind: [] for kind in starts}
    while loop.time_s < starts["garbage"] + FAIL_S:
        t = loop.time_s
        loop.tick()
        now = [kind for kind, at in starts.items() if at <= t]
        if now:
            texts[now[-1]] += [text for _sev, text in loop.core.drain_events()]
    tr = loop.trace.arrays()
    worst = {}
    for kind, at in starts.items():
        window = (tr["t"] >= at) & (tr["t"] < at + FAIL_S)
        worst[kind] = float(np.max(np.abs(tr["alt"][window] - TARGET_M)))
    return worst, texts


@pytest.mark.parametrize("shift_s", [0.0, 0.04])
def test_a_stuck_rangefinder_is_dropped_and_garbage_moves_nothing(shift_s):
    worst, texts = flight(shift_s)
    # The same reading for 1 s (20 readings) and it is dropped: the barometer holds the height, not a frozen one.
    assert "EKF: rangefinder stuck: the same reading for 1 s" in texts["stuck"], texts["stuck"]
    assert "EKF: rangefinder restored" in texts["stuck"]  # its readings move again and pass once it is cleared
    assert "EKF: rangefinder dropped: innovations fail gate" in texts["garbage"], texts["garbage"]
    assert "EKF: rangefinder dropped: innovations fail gate" not in texts["stuck"]  # the healthy one stays
    assert worst["stuck"] < 0.4, worst
    assert worst["garbage"] < 0.2, worst  # no garbage sample that lands inside the gate is fused alone
