"""The random streams of the sim and of the closed loop: each sensor and the wind draw from a generator seeded
with (stream, --seed), apart from the barometer's noise (seeded with --seed alone), so adding or removing one
leaves the others' draws, and a baro-only flight, as they were."""

GPS_STREAM = 1
RNG_STREAM = 2
WIND_STREAM = 3
BARO_DRIFT_STREAM = 4
INJECT_STREAM = 5  # the random values of an injected GARBAGE failure
IMU_STREAM = 6  # the IMU: each kind of error a sub-stream of its own, (IMU_STREAM, sub-stream, --seed)
