"""The random streams of the sim and of the closed loop: each sensor and the wind draw from a generator seeded
with (stream, --seed), apart from the barometer's noise (seeded with --seed alone), so adding or removing one
leaves the others' draws, and a baro-only flight, as they were. A sensor that draws one normal at a time takes them
from :func:`normals`: the same sequence, drawn in blocks."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

GPS_STREAM = 1
RNG_STREAM = 2
WIND_STREAM = 3
BARO_DRIFT_STREAM = 4
INJECT_STREAM = 5  # the random values of an injected GARBAGE failure
IMU_STREAM = 6  # the IMU: each kind of error a sub-stream of its own, (IMU_STREAM, sub-stream, --seed)
NORMAL_BLOCK = 1024  # normals drawn at once (one ``standard_normal()`` a call cost the sim 2 us a reading)


def normals(rng: np.random.Generator) -> Callable[[], float]:
    """``rng``'s standard normals one call at a time, drawn :data:`NORMAL_BLOCK` at once: the sequence
    ``float(rng.standard_normal())`` gives call by call (numpy's Generator fills an array draw by draw,
    ``tests/unit/test_plant.py``), at a tenth of the cost. The generator runs up to a block ahead of what was used."""
    buf: list[float] = []

    def draw() -> float:
        if not buf:
            buf.extend(reversed(rng.standard_normal(NORMAL_BLOCK).tolist()))
        return buf.pop()

    return draw
