"""The instance plan and shared numbers (autopilot.wire.instance), and the command lines that use them."""

import math

import pytest

from autopilot.core.errors import ConfigError
from autopilot.shell.cli import default_endpoints
from autopilot.wire import instance
from autopilot.wire.instance import check_rate, instance_ok, period_us, ports, rate_ok, sysid_for
from sim_bridge.sim.cli import build_parser
from sim_bridge.sim.config import SimConfig
from sim_bridge.sitl import launcher

pytestmark = pytest.mark.unit


def test_ports_of_instances_0_and_3():
    assert ports(0) == {"sim": 4560, "qgc": 14550, "mavsdk": 14540, "tcp": 5760}
    assert ports(3) == {"sim": 4590, "qgc": 14580, "mavsdk": 14543, "tcp": 5790}
    assert (sysid_for(0), sysid_for(3), instance.SIM_SYSID) == (1, 4, 250)
    assert [e.url for e in default_endpoints(3)] == [
        "udpout:127.0.0.1:14580",
        "udpout:127.0.0.1:14543",
        "tcpin:127.0.0.1:5790",
    ]
    assert launcher.Instance(3, log_dir=None, state_dir=None).ports == ports(3)
    assert launcher.Instance(3, log_dir=None, state_dir=None).sysid == 4


def test_instances_whose_mavsdk_port_is_another_qgc_port_are_refused():
    assert [i for i in range(100) if not instance_ok(i)] == [10, 20, 30, 40, 50, 60, 70, 80, 90]
    assert instance_ok(11) and instance_ok(0) and instance_ok(99)
    assert not instance_ok(10) and not instance_ok(20) and not instance_ok(-1) and not instance_ok(100)
    qgc = {ports(i)["qgc"] for i in range(100) if instance_ok(i)}
    assert not qgc & {ports(i)["mavsdk"] for i in range(100) if instance_ok(i)}


def test_home_in_degrees_and_e7():
    assert (instance.HOME_LAT_DEG, instance.HOME_LON_DEG) == (47.397742, 8.545594)
    assert (instance.HOME_LAT_E7, instance.HOME_LON_E7) == (473977420, 85455940)


@pytest.mark.parametrize("rate_hz,want_us", [(100.0, 10000), (400.0, 2500), (160.0, 6250), (50.0, 20000)])
def test_period_us(rate_hz, want_us):
    assert period_us(rate_hz) == want_us and rate_ok(rate_hz)


@pytest.mark.parametrize(
    "rate_hz,text",
    [
        (300.0, "--rate-hz 300: use 50-500 Hz with a whole-microsecond period (e.g. 50, 100, 200, 250, 400, 500)"),
        (49.0, "--rate-hz 49: use 50-500 Hz with a whole-microsecond period (e.g. 50, 100, 200, 250, 400, 500)"),
        (math.nan, "--rate-hz nan: use 50-500 Hz with a whole-microsecond period (e.g. 50, 100, 200, 250, 400, 500)"),
    ],
)
def test_check_rate_message(rate_hz, text):
    with pytest.raises(ConfigError) as exc:
        check_rate(rate_hz)
    assert str(exc.value) == text
    args = build_parser().parse_args([])
    args.rate_hz = rate_hz
    with pytest.raises(ConfigError) as sim_exc:
        SimConfig.from_args(args)
    assert str(sim_exc.value) == text  # the sim prints the same words


@pytest.mark.parametrize("rate_hz", [50, 100, 125, 160, 200, 250, 400, 500])
def test_rates_with_whole_microsecond_periods_are_accepted(rate_hz):
    assert check_rate(float(rate_hz)) == rate_hz
    assert SimConfig.from_args(build_parser().parse_args(["--rate-hz", str(rate_hz)])).rate_hz == rate_hz


@pytest.mark.parametrize("rate_hz", [49.0, 300.0, 333.333, 501.0, 0.0, -100.0, math.nan])
def test_other_rates_are_refused(rate_hz):
    with pytest.raises(ConfigError):
        check_rate(rate_hz)
    args = build_parser().parse_args([])
    args.rate_hz = rate_hz
    with pytest.raises(ConfigError, match="whole-microsecond"):
        SimConfig.from_args(args)


def test_the_ground_station_tools_copy_of_the_ports_is_the_plan():
    """gcs_scripts may not import the autopilot, so it keeps the port numbers it needs: they must stay equal."""
    from autopilot.wire import instance
    from gcs_scripts import ports as gcs_ports

    for name in ("BASE_QGC_PORT", "BASE_MAVSDK_PORT", "BASE_TCP_PORT"):
        assert getattr(gcs_ports, name) == getattr(instance, name), name
    p = instance.ports(0)
    assert (p["qgc"], p["mavsdk"], p["tcp"]) == (
        gcs_ports.BASE_QGC_PORT,
        gcs_ports.BASE_MAVSDK_PORT,
        gcs_ports.BASE_TCP_PORT,
    )
