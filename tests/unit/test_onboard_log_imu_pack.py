"""The onboard log's IMU, VIBE and XKF2 rows, packed exactly (MessageFormat.pack_exact with the integer fields
converted by the log), are the bytes the converting MessageFormat.pack gives, edge values included: NaN and
out-of-range biases, fields and rates, a clip count beyond uint32."""

from __future__ import annotations

import math

import pytest

from autopilot.core.records import ImuHealth
from autopilot.shell.onboard_log import imu_rows
from autopilot.shell.telemetry_imu import ImuState
from autopilot.wire import dataflash as df

pytestmark = pytest.mark.unit


def _converted(time_s: float, st: ImuState, h: ImuHealth) -> bytes:
    """The rows through the converting pack, from the raw values."""
    t_us = max(0, int(round(time_s * 1e6)))
    (gx, gy, gz), (ax, ay, az) = st.gyro_rps, st.accel_mps2
    rate = df.clamp_int("H", st.rate_hz)
    imu = df.IMU.pack(t_us, 0, gx, gy, gz, ax, ay, az, 0, 0, 0.0, int(h.gyro_healthy), int(h.accel_healthy), rate, rate)
    mag = [df.clamp_int("h", b * 1000.0) for b in st.mag_gauss]
    xkf2 = df.XKF2.pack(t_us, 0, 0.0, 0.0, -h.accel_bias_mps2, 0.0, 0.0, 0, 0, 0, *mag, 0.0, 0.0, 0.0)
    return imu + df.VIBE.pack(t_us, 0, *st.vibe_mps2, st.clips) + xkf2


@pytest.mark.parametrize(
    ("bias", "mag", "rate_hz", "clips"),
    [(0.123456, (0.2, -0.01, 0.4), 100.0, 0), (math.nan, (math.nan, 40.0, -40.0), 1e9, 2**33),
     (-400.0, (math.inf, 0.0, -0.0), -5.0, 7), (0.004999, (0.0325, -0.0325, 0.0005), 399.6, 2**32 - 1)],
)  # fmt: skip
def test_exact_rows_are_the_converted_ones(bias: float, mag: tuple, rate_hz: float, clips: int) -> None:
    st = ImuState(12.3456785, (0.1, -0.2, -9.81), (0.01, math.nan, -0.03), mag, (0.5, 0.25, 1.5), clips, rate_hz)
    h = ImuHealth(True, True, True, False, True, True, True, bias)
    assert imu_rows(st, 12.3456785, h) == _converted(12.3456785, st, h)
