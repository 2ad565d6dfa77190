"""IMU failure injection, unit level: the shell accepts FAILURE_UNIT_SENSOR_ACCEL, _GYRO and _MAG and forwards them;
the sim applies them in its IMU (HIL_SENSOR's bits clear for a sensor that is OFF)."""

import math
from types import SimpleNamespace

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.core.params import ParamSet
from autopilot.shell.failure_service import FailureInjector
from autopilot.wire.dialect import MAV
from sim_bridge.sim.cli import build_parser
from sim_bridge.sim.config import SimConfig
from sim_bridge.sim.process import Sim

pytestmark = pytest.mark.unit

IMU_UNITS = {
    MAV.FAILURE_UNIT_SENSOR_ACCEL: "accelerometer",
    MAV.FAILURE_UNIT_SENSOR_GYRO: "gyro",
    MAV.FAILURE_UNIT_SENSOR_MAG: "magnetometer",
}


def injector():
    forwarded, said = [], []
    params = ParamSet()
    params.set("SIM_FAIL_EN", 1)
    return FailureInjector(params, lambda u, t: forwarded.append((u, t)), lambda _s, t: said.append(t)), forwarded, said


@pytest.mark.parametrize("unit,name", sorted(IMU_UNITS.items()))
def test_the_shell_accepts_and_forwards_each_imu_sensor(unit, name):
    inj, forwarded, said = injector()
    for kind in range(8):
        result, reason = inj.inject(SimpleNamespace(p=[unit, kind, 0]), None)
        assert (result, reason) == (MAV.MAV_RESULT_ACCEPTED, "")
    assert forwarded == [(unit, kind) for kind in range(8)]
    assert said[1] == f"Failure injected: {name} off"
    assert inj.inject(SimpleNamespace(p=[unit, 1, 2]), None)[0] == MAV.MAV_RESULT_DENIED  # no second instance


def hil_sensor(sim):
    (m,) = [m for m in mavlink.MAVLink(None).parse_buffer(sim.frame()) if m.get_type() == "HIL_SENSOR"]
    sim._advance(0.0)
    return m


def test_the_sim_applies_an_injected_imu_failure_to_hil_sensor(capsys):
    sim = Sim(SimConfig.from_args(build_parser().parse_args(["--port", "0"])))
    try:
        assert hil_sensor(sim).fields_updated == 0b111111111
        sim.inject(MAV.FAILURE_UNIT_SENSOR_ACCEL, MAV.FAILURE_TYPE_OFF)
        m = hil_sensor(sim)
        assert m.fields_updated == 0b111111000 and all(math.isnan(v) for v in (m.xacc, m.yacc, m.zacc))
        assert math.isfinite(m.zgyro) and math.isfinite(m.zmag)
        sim.inject(MAV.FAILURE_UNIT_SENSOR_MAG, MAV.FAILURE_TYPE_OFF)
        assert hil_sensor(sim).fields_updated == 0b000111000
        sim.inject(MAV.FAILURE_UNIT_SENSOR_ACCEL, MAV.FAILURE_TYPE_OK)
        sim.inject(MAV.FAILURE_UNIT_SENSOR_MAG, MAV.FAILURE_TYPE_OK)
        sim.inject(MAV.FAILURE_UNIT_SENSOR_GYRO, MAV.FAILURE_TYPE_STUCK)
        first, second = hil_sensor(sim), hil_sensor(sim)
        assert first.fields_updated == 0b111111111 and (first.xgyro, first.zgyro) == (second.xgyro, second.zgyro)
        assert first.zacc != second.zacc  # the accelerometer still reads its noise
        sim.inject(MAV.FAILURE_UNIT_SENSOR_ACCEL, 99)  # not a FAILURE_TYPE: ignored
        assert hil_sensor(sim).fields_updated == 0b111111111
        assert sim.failures is None  # the barometer's, GPS's and rangefinder's failures untouched
    finally:
        sim.close()
    out = capsys.readouterr().out
    assert "failure unit 1 OFF" in out and "failure unit 2 OFF" in out and "failure unit 0 STUCK" in out


def test_without_an_imu_an_imu_failure_is_ignored():
    sim = Sim(SimConfig.from_args(build_parser().parse_args(["--port", "0", "--no-imu"])))
    try:
        sim.inject(MAV.FAILURE_UNIT_SENSOR_ACCEL, MAV.FAILURE_TYPE_OFF)
        types = [m.get_type() for m in mavlink.MAVLink(None).parse_buffer(sim.frame())]
        assert "HIL_SENSOR" not in types and types[-1] == "SCALED_PRESSURE"
    finally:
        sim.close()
