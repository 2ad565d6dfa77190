"""vtol-sim's typed configuration and the sensor-fault schedule: the same checks and one-line messages as the
command line always gave, and faults as pure functions of sim time."""

import math

import pytest

from autopilot.core.errors import ConfigError
from sim_bridge.plant.faults import SensorFaults
from sim_bridge.sim.cli import build_parser, main
from sim_bridge.sim.config import SimConfig

pytestmark = pytest.mark.unit


@pytest.mark.parametrize(
    "argv,message",
    [
        (
            ["--rate-hz", "300"],
            "--rate-hz 300: use 50-500 Hz with a whole-microsecond period (e.g. 50, 100, 200, 250, 400, 500)",
        ),
        (["--spin-us", "-1"], "--spin-us -1: use 0 (off) to 100000"),
        (["--speed", "-2"], "--speed -2.0: use 0 (as fast as possible) or a positive factor"),
        (["--initial-alt", "-1"], "--initial-alt -1.0: must be >= 0"),
        (["--baro-noise", "nan"], "--baro-noise nan: must be >= 0"),
        (["--mass", "0"], "--mass 0.0: must be > 0"),
        (["--duration", "0"], "--duration 0.0: must be > 0"),
    ],
)
def test_bad_options_give_todays_one_line_and_exit_2(argv, message, capsys):
    with pytest.raises(ConfigError) as err:
        SimConfig.from_args(build_parser().parse_args(argv))
    assert str(err.value) == message
    assert main(argv) == 2
    assert capsys.readouterr().err == f"vtol-sim: {message}\n"


def test_port_follows_the_instance_unless_given():
    assert SimConfig.from_args(build_parser().parse_args(["-I", "3"])).port == 4590
    assert SimConfig.from_args(build_parser().parse_args(["-I", "3", "--port", "0"])).port == 0


def test_config_is_frozen():
    cfg = SimConfig()
    with pytest.raises(AttributeError):
        cfg.rate_hz = 200.0  # type: ignore[misc]


def test_baro_faults_are_half_open_windows_on_sim_time():
    f = SensorFaults(baro_fail_at_s=2.0, baro_fail_for_s=0.5, baro_glitch_at_s=5.0, baro_glitch_m=15.0)
    assert f.baro_scheduled
    assert f.baro_at(1.99) == (False, 0.0)
    assert f.baro_at(2.0) == (True, 0.0)
    assert f.baro_at(2.5) == (False, 0.0)
    assert f.baro_at(5.0) == (False, 15.0) and f.baro_at(5.99) == (False, 15.0) and f.baro_at(6.0) == (False, 0.0)
    assert not SensorFaults().baro_scheduled


def test_gust_is_a_window_of_constant_force_or_none():
    assert SensorFaults().disturbance() is None
    gust = SensorFaults(gust_n=-3.0, gust_at_s=1.0, gust_for_s=2.0).disturbance()
    assert [gust(t) for t in (0.99, 1.0, 2.99, 3.0)] == [0.0, -3.0, -3.0, 0.0]
    assert SensorFaults(gust_n=4.0).disturbance()(math.nextafter(1e9, 0)) == 4.0


def test_gps_and_battery_options():
    cfg = SimConfig.from_args(
        build_parser().parse_args(["--gps-noise-m", "3", "--gps-tau-s", "10", "--battery-mah", "300",
                                   "--battery-cells", "6", "--gps-fail-at", "20", "--gps-fail-silent"])
    )  # fmt: skip
    assert (cfg.gps.noise_m, cfg.gps.tau_s, cfg.battery.capacity_mah, cfg.battery.cells) == (3.0, 10.0, 300.0, 6)
    assert (
        cfg.faults.gps_scheduled and cfg.faults.gps_at(19.9) == (False, False) and cfg.faults.gps_at(20) == (True, True)
    )
    off = SimConfig.from_args(build_parser().parse_args(["--no-gps", "--no-battery"]))
    assert off.gps is None and off.battery is None
    default = SimConfig.from_args(build_parser().parse_args([]))
    assert default.gps.noise_m == 1.5 and default.battery.capacity_mah == 5000 and default.battery.cells == 4
    assert not default.faults.gps_scheduled


@pytest.mark.parametrize(
    "argv,start",
    [
        (["--gps-noise-m", "-1"], "--gps-noise-m / --gps-tau-s: GpsConfig.noise_m"),
        (["--battery-cells", "0"], "--battery-*: BatteryConfig.cells"),
        (["--power-efficiency", "2"], "--battery-*: BatteryConfig.efficiency"),
        (["--gps-fail-at", "5", "--gps-fail-for", "0"], "--gps-fail-at 5.0 --gps-fail-for 0.0"),
    ],
)
def test_bad_gps_and_battery_options(argv, start):
    with pytest.raises(ConfigError) as err:
        SimConfig.from_args(build_parser().parse_args(argv))
    assert str(err.value).startswith(start)
