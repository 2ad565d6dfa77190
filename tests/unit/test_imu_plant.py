"""The sim's IMU model (sim_bridge.plant.imu): each kind of error, its own random stream, each failure type."""

import math

import numpy as np
import pytest

from autopilot.core.records import IMU_ACCEL_BITS, IMU_GYRO_BITS, IMU_MAG_BITS
from sim_bridge.plant import injection
from sim_bridge.plant.imu import (
    ALL_FIELDS,
    EARTH_FIELD_GAUSS,
    GARBAGE_GYRO_RPS,
    WRONG_ACCEL_MPS2,
    WRONG_GYRO_RPS,
    ImuConfig,
    ImuModel,
)

pytestmark = pytest.mark.unit

G = 9.81
DT_S = 0.01
QUIET = ImuConfig(accel_noise_mps2=0.0, gyro_noise_rps=0.0, mag_noise_gauss=0.0)
GYRO, ACCEL, MAG = 0, 1, 2  # FAILURE_UNIT_SENSOR_*


def reads(config, n, accel_up=0.0, seed=1):
    imu = ImuModel(config, seed, DT_S)
    return np.array([imu.read(accel_up, k) for k in range(n)])


def test_a_quiet_imu_at_rest_reads_minus_g_no_rotation_and_the_earth_field():
    r = reads(QUIET, 3)
    for row in r:
        assert tuple(row[:3]) == (0.0, 0.0, -G)
        assert tuple(row[3:6]) == (0.0, 0.0, 0.0)
        assert tuple(row[6:9]) == EARTH_FIELD_GAUSS
        assert int(row[9]) == ALL_FIELDS == 0b111111111


def test_the_vertical_acceleration_is_felt_on_z():
    r = reads(QUIET, 2, accel_up=2.0)
    assert r[0, 2] == pytest.approx(-(2.0 + G))
    free_fall = reads(QUIET, 1, accel_up=-G)
    assert free_fall[0, 2] == pytest.approx(0.0, abs=1e-12)


def test_the_default_imu_is_on_and_noisy_with_the_stated_sigmas():
    c = ImuConfig()
    assert c.accel_noise_mps2 > 0 and c.gyro_noise_rps > 0 and c.mag_noise_gauss > 0
    r = reads(c, 20_000)
    assert np.std(r[:, 0:3], axis=0) == pytest.approx([c.accel_noise_mps2] * 3, rel=0.03)
    assert np.mean(r[:, 2]) == pytest.approx(-G, abs=4 * c.accel_noise_mps2 / math.sqrt(20_000))
    assert np.std(r[:, 3:6], axis=0) == pytest.approx([c.gyro_noise_rps] * 3, rel=0.03)
    assert np.std(r[:, 6:9], axis=0) == pytest.approx([c.mag_noise_gauss] * 3, rel=0.03)
    assert np.mean(r[:, 6:9], axis=0) == pytest.approx(EARTH_FIELD_GAUSS, abs=1e-4)
    # independent samples: no correlation from one tick to the next (also across the draw blocks of 1024)
    z = r[:, 2] - r[:, 2].mean()
    assert abs(np.dot(z[:-1], z[1:]) / np.dot(z, z)) < 0.03


def test_bias_and_scale_factor():
    r = reads(ImuConfig(accel_noise_mps2=0.0, accel_bias_mps2=0.3, accel_scale=0.02, gyro_bias_rps=0.01,
                        gyro_noise_rps=0.0, mag_noise_gauss=0.0), 2, accel_up=1.0)  # fmt: skip
    assert r[0, 0] == pytest.approx(0.3) and r[0, 1] == pytest.approx(0.3)
    assert r[0, 2] == pytest.approx(-(1.0 + G) * 1.02 + 0.3)
    assert tuple(r[0, 3:6]) == pytest.approx((0.01, 0.01, 0.01))


def test_the_bias_drift_is_a_random_walk_growing_with_the_root_of_time():
    c = ImuConfig(accel_noise_mps2=0.0, accel_drift_mps2_rts=0.01)
    n, runs = 4000, 60  # 40 s, past several draw blocks
    ends = np.array([[reads(c, n, seed=s)[k, 2] + G for k in (n // 4 - 1, n - 1)] for s in range(runs)])
    # sigma after t seconds: 0.01 * sqrt(t); 10 s and 40 s
    assert np.std(ends[:, 0]) == pytest.approx(0.01 * math.sqrt(10.0), rel=0.3)
    assert np.std(ends[:, 1]) == pytest.approx(0.01 * math.sqrt(40.0), rel=0.3)
    one = reads(c, n, seed=1)[:, 2] + G
    assert np.max(np.abs(np.diff(one))) < 0.01 * math.sqrt(DT_S) * 6  # a walk: small steps, no jumps at block edges


def test_clipping_holds_each_axis_at_the_range():
    c = ImuConfig(accel_noise_mps2=0.0, clip_mps2=4 * 9.80665)
    r = reads(c, 2, accel_up=50.0)
    assert r[0, 2] == -4 * 9.80665
    assert reads(ImuConfig(accel_noise_mps2=0.0), 1, accel_up=200.0)[0, 2] == -16 * 9.80665
    loud = ImuConfig(accel_noise_mps2=0.0, vib_mps2=50.0, vib_freq_hz=37.0, clip_mps2=2 * 9.80665)
    r = reads(loud, 2000)
    assert np.max(np.abs(r[:, 0:3])) == pytest.approx(2 * 9.80665)


@pytest.mark.parametrize("freq_hz", [37.0, 100.0, 180.0])  # 100 Hz: the tick rate itself, aliased onto DC
def test_vibration_has_the_rms_of_its_amplitude_and_only_with_the_motors_on(freq_hz):
    c = ImuConfig(accel_noise_mps2=0.0, vib_mps2=2.0, vib_freq_hz=freq_hz)
    r = reads(c, 20_000)
    z = r[:, 2] + G
    assert np.sqrt(np.mean(z**2)) == pytest.approx(2.0 / math.sqrt(2.0), rel=0.1)
    assert np.max(np.abs(z)) <= 2.0 + 1e-9
    assert np.sqrt(np.mean(r[:, 0] ** 2)) == pytest.approx(2.0 / math.sqrt(2.0), rel=0.1)
    imu = ImuModel(c, 1, DT_S)
    imu.motors_on = False
    assert all(imu.read(0.0, k)[2] == -G for k in range(100))


def test_each_error_has_its_own_stream():
    """Turning on the drift or the vibration leaves the noise draws as they were, and the reverse."""
    base = reads(ImuConfig(), 3000)
    with_drift = reads(ImuConfig(accel_drift_mps2_rts=0.01), 3000)
    assert np.array_equal(base[:, 3:], with_drift[:, 3:])  # gyro, mag untouched
    vib = ImuConfig(vib_mps2=1.0, vib_freq_hz=50.0)
    quiet_vib = ImuConfig(accel_noise_mps2=0.0, vib_mps2=1.0, vib_freq_hz=50.0)
    noise_only = reads(ImuConfig(), 3000)[:, 2] + G
    assert reads(vib, 3000)[:, 2] + G == pytest.approx(noise_only + reads(quiet_vib, 3000)[:, 2] + G, abs=1e-9)
    no_mag = reads(ImuConfig(mag_noise_gauss=0.0), 3000)
    assert np.array_equal(base[:, :6], no_mag[:, :6])
    assert not np.array_equal(base[:, 2], reads(ImuConfig(), 3000, seed=2)[:, 2])


def test_bad_values_are_refused():
    for kw in ({"accel_noise_mps2": -1.0}, {"accel_noise_mps2": math.nan}, {"clip_mps2": 1.0},
               {"accel_scale": 0.7}, {"vib_mps2": 1.0}, {"accel_bias_mps2": 20.0}, {"gyro_bias_rps": math.inf},
               {"accel_drift_mps2_rts": -0.1}):  # fmt: skip
        with pytest.raises(ValueError, match="ImuConfig"):
            ImuConfig(**kw)


def failed(config, unit, kind, n=5, at=2, accel_up=0.0):
    imu = ImuModel(config, 1, DT_S)
    out = []
    for k in range(n):
        if k == at:
            imu.inject(unit, kind, k)
        out.append(imu.read(accel_up + 0.1 * k, k))
    return out


def test_off_clears_that_sensors_bits_and_gives_nan():
    for unit, cols, bits in ((ACCEL, slice(0, 3), IMU_ACCEL_BITS), (GYRO, slice(3, 6), IMU_GYRO_BITS),
                             (MAG, slice(6, 9), IMU_MAG_BITS)):  # fmt: skip
        out = failed(ImuConfig(), unit, injection.OFF)
        assert out[1][9] == ALL_FIELDS
        assert out[3][9] == ALL_FIELDS & ~bits
        assert all(math.isnan(v) for v in out[3][cols])
        others = [v for i, v in enumerate(out[3][:9]) if i not in range(9)[cols]]
        assert all(math.isfinite(v) for v in others)
    back = ImuModel(ImuConfig(), 1, DT_S)
    back.inject(ACCEL, injection.OFF, 0)
    back.inject(ACCEL, injection.OK, 1)
    assert back.read(0.0, 2)[9] == ALL_FIELDS


def test_stuck_holds_the_values_of_the_moment():
    out = failed(ImuConfig(), ACCEL, injection.STUCK, n=8)
    assert out[2][:3] == out[7][:3] and out[7][9] == ALL_FIELDS
    assert out[7][3:6] != out[2][3:6]  # the gyro still reads its noise


def test_garbage_is_random_within_the_range():
    out = np.array(failed(ImuConfig(), GYRO, injection.GARBAGE, n=500, at=0))
    assert np.std(out[:, 3:6]) > GARBAGE_GYRO_RPS / 3
    assert np.max(np.abs(out[:, 3:6])) <= GARBAGE_GYRO_RPS
    accel = np.array(failed(ImuConfig(), ACCEL, injection.GARBAGE, n=500, at=0))
    assert np.max(np.abs(accel[:, 2])) > 50.0 and np.max(np.abs(accel[:, :3])) <= 16 * 9.80665


def test_wrong_reads_plausible_but_false_values():
    accel = failed(QUIET, ACCEL, injection.WRONG, n=4, at=2)
    assert accel[3][2] == pytest.approx(-(0.3 + G) + WRONG_ACCEL_MPS2)
    gyro = failed(QUIET, GYRO, injection.WRONG, n=4, at=2)
    assert gyro[3][3:6] == pytest.approx((WRONG_GYRO_RPS,) * 3)
    mag = failed(QUIET, MAG, injection.WRONG, n=4, at=2)
    assert math.hypot(*mag[3][6:9]) == pytest.approx(math.hypot(*EARTH_FIELD_GAUSS))
    assert mag[3][6:9] != EARTH_FIELD_GAUSS


def test_slow_delayed_and_intermittent_go_through_the_generic_failure():
    slow = failed(ImuConfig(), ACCEL, injection.SLOW, n=12, at=0)
    assert [r[9] & IMU_ACCEL_BITS for r in slow] == [IMU_ACCEL_BITS if k % 5 == 0 else 0 for k in range(12)]
    delayed = failed(QUIET, ACCEL, injection.DELAYED, n=150, at=0, accel_up=0.0)
    assert delayed[50][9] & IMU_ACCEL_BITS == 0
    assert delayed[120][2] == pytest.approx(-(0.1 * 20 + G))  # the sample of tick 20, 1 s (100 ticks) late
    inter = failed(ImuConfig(), MAG, injection.INTERMITTENT, n=250, at=0)
    assert inter[50][9] & IMU_MAG_BITS and not inter[150][9] & IMU_MAG_BITS and inter[210][9] & IMU_MAG_BITS


def test_the_imu_leaves_the_other_sensors_draws_and_the_truth_as_they_were(tmp_path):
    """vtol-sim with the IMU (default) and with --no-imu: every other message of every frame is the same."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from sim_bridge.plant.dynamics import PlantParams
    from sim_bridge.sim.cli import build_parser
    from sim_bridge.sim.config import SimConfig
    from sim_bridge.sim.process import Sim

    def fly(*argv):
        csv = tmp_path / f"truth{len(argv)}.csv"
        args = ["--port", "0", "--seed", "4", "--truth-csv", str(csv), *argv]
        sim, parser, seen = Sim(SimConfig.from_args(build_parser().parse_args(args))), mavlink.MAVLink(None), []
        try:
            for k in range(300):
                msgs = parser.parse_buffer(sim.frame())
                seen.append([(m.get_type(), m.to_dict()) for m in msgs if m.get_type() != "HIL_SENSOR"])
                sim._advance(PlantParams().u_hover * (1.1 if k < 150 else 0.9))
        finally:
            sim.close()
        return seen, csv.read_text()

    with_imu, truth_with = fly("--imu-accel-drift-mps2-rts", "0.01", "--imu-vib-mps2", "1", "--imu-vib-freq-hz", "80")
    without, truth_without = fly("--no-imu")
    assert {t for frame in with_imu for t, _ in frame} >= {"SIM_STATE", "HIL_GPS", "DISTANCE_SENSOR", "SCALED_PRESSURE"}
    assert with_imu == without  # the sequence numbers are not in to_dict(); every field is
    assert truth_with == truth_without
