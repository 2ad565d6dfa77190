"""MAV_CMD_INJECT_FAILURE (MAVLink common.xml): inject a sensor failure into the simulator, as PX4's failure
injection does, gated by ``SIM_FAIL_EN`` (PX4's ``SYS_FAILURE_EN``).

Units: FAILURE_UNIT_SENSOR_BARO, _GPS, _DISTANCE_SENSOR and the IMU's _ACCEL, _GYRO and _MAG; types FAILURE_TYPE OK …
INTERMITTENT (their meanings: :mod:`sim_bridge.plant.injection`). param3, the instance, is 0 (all) or 1 (our one
sensor of each kind). Other units are UNSUPPORTED, as PX4 NACKs the combinations nothing implements; with
``SIM_FAIL_EN`` 0 every injection is DENIED with a STATUSTEXT that says why. An accepted one is forwarded to the sim
over the sim link (so the fault is in the sensor, not in the autopilot's reading of it) and announced with a
STATUSTEXT.
"""

from __future__ import annotations

from collections.abc import Callable

from autopilot.core.params import ParamSet
from autopilot.core.records import Severity
from autopilot.wire.dialect import MAV

UNITS = {
    MAV.FAILURE_UNIT_SENSOR_BARO: "baro",
    MAV.FAILURE_UNIT_SENSOR_GPS: "GPS",
    MAV.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR: "rangefinder",
    MAV.FAILURE_UNIT_SENSOR_ACCEL: "accelerometer",
    MAV.FAILURE_UNIT_SENSOR_GYRO: "gyro",
    MAV.FAILURE_UNIT_SENSOR_MAG: "magnetometer",
}
TYPES = ("ok", "off", "stuck", "garbage", "wrong", "slow", "delayed", "intermittent")  # FAILURE_TYPE 0..7


class FailureInjector:
    """``inject(cmd, reply) -> (MAV_RESULT, reason)`` for the command handler's table. Collaborators: the parameter
    table (``SIM_FAIL_EN``), the sim link's forwarder and a STATUSTEXT callback."""

    def __init__(
        self, params: ParamSet, forward: Callable[[int, int], None], text: Callable[[Severity, str], None]
    ) -> None:
        self.params = params
        self.forward = forward
        self.text = text

    def inject(self, cmd, _reply) -> tuple[int, str]:
        unit, kind, instance = cmd.p[0], cmd.p[1], cmd.p[2]
        try:
            unit_i, kind_i, inst_i = int(unit), int(kind), int(instance or 0)
        except (TypeError, ValueError, OverflowError):
            return MAV.MAV_RESULT_DENIED, "inject failure: unit, type and instance must be numbers"
        name = UNITS.get(unit_i)
        if name is None:
            return MAV.MAV_RESULT_UNSUPPORTED, f"inject failure: unit {unit_i} not supported"
        if not 0 <= kind_i < len(TYPES):
            return MAV.MAV_RESULT_UNSUPPORTED, f"inject failure: type {kind_i} not supported"
        if inst_i not in (0, 1):
            return MAV.MAV_RESULT_DENIED, f"inject failure: no {name} instance {inst_i}"
        if self.params["SIM_FAIL_EN"] != 1:
            return MAV.MAV_RESULT_DENIED, "inject failure: disabled (SIM_FAIL_EN 0)"
        self.forward(unit_i, kind_i)
        self.text(Severity.WARNING, f"Failure injected: {name} {TYPES[kind_i]}")
        return MAV.MAV_RESULT_ACCEPTED, ""
