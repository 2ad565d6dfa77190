"""The compiled modules (autopilot.native, setup.py: the flight core and the per-tick path) fly bit for bit as their
sources do."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot import native

pytestmark = pytest.mark.closed_loop
ROOT = Path(__file__).resolve().parents[2]

# Seeded IMU flights in process, hashed tick by tick: a hover with gusts on a heavier vehicle, a noisy IMU with bias,
# drift and vibration, and each accelerometer failure in flight (the filter's resets, the rebuild on the model).
FLIGHTS = """
import hashlib, importlib, json, numpy as np
from sim_bridge.batch import closed_loop, imu_flight
from sim_bridge.plant.imu import ImuConfig
from autopilot import native
from autopilot import COMPILED_MODULES
loops = []
init = closed_loop.ClosedLoop.__init__
def keep(self, *a, **k):
    init(self, *a, **k)
    loops.append(self)
closed_loop.ClosedLoop.__init__ = keep
noisy = ImuConfig(accel_bias_mps2=0.3, accel_drift_mps2_rts=0.01, vib_mps2=2.0, vib_freq_hz=80.0, accel_scale=0.02)
cases = [dict(mass_kg=3.0, gust_n=3.0), dict(imu=noisy, mass_kg=2.0)] + [dict(fail=(1, t, 12.0)) for t in (1, 2, 3, 4)]
h = hashlib.sha256()
for seed, case in enumerate(cases, 1):
    figures = imu_flight.fly(seed=seed, **case)
    for name, values in sorted(vars(loops[-1].trace).items()):
        if isinstance(values, list):
            h.update(name.encode() + np.asarray(values, dtype=float).tobytes())
    h.update(repr(sorted(figures.items())).encode())
compiled = [n for n in native.compiled_names() if not importlib.import_module(n).__file__.endswith(".py")]
print(json.dumps({"compiled": compiled, "said": list(COMPILED_MODULES), "digest": h.hexdigest()}))
"""


def _fly(pure: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k != native.PURE_ENV}
    if pure:
        env[native.PURE_ENV] = "1"
    out = subprocess.run([sys.executable, "-c", FLIGHTS], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=300, check=True)  # fmt: skip
    return json.loads(out.stdout.splitlines()[-1])


def test_the_compiled_core_flies_bit_for_bit_as_its_sources():
    compiled, sources = _fly(pure=False), _fly(pure=True)
    assert sources["compiled"] == []
    if not compiled["compiled"]:
        pytest.skip("the install compiled nothing (no C compiler, or VTOL_PURE_PYTHON at install): nothing to compare")
    assert compiled["compiled"] == native.compiled_names()
    assert compiled["said"] == compiled["compiled"] and sources["said"] == []  # what vtol-bench reports
    assert compiled["digest"] == sources["digest"]
