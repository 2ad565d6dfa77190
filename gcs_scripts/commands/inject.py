"""``vtol-gcs inject SENSOR TYPE``: inject a sensor failure (MAV_CMD_INJECT_FAILURE) into a simulated vehicle.

SENSOR is ``baro``, ``gps``, ``rangefinder``, ``accel``, ``gyro`` or ``mag`` (FAILURE_UNIT_SENSOR_BARO, _GPS,
_DISTANCE_SENSOR, _ACCEL, _GYRO, _MAG); TYPE one of
FAILURE_TYPE's ``ok`` (clear), ``off``, ``stuck``, ``garbage``, ``wrong``, ``slow``, ``delayed``, ``intermittent``.
The vehicle refuses it unless its ``SIM_FAIL_EN`` parameter is 1 (exit 1, with the vehicle's reason).
"""

from __future__ import annotations

import sys

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .. import cli_support
from ..cli_support import Context, Result

NAME = "inject"
HELP = "inject a sensor failure into a simulated vehicle (needs SIM_FAIL_EN 1)"

SENSORS = {
    "baro": mavlink.FAILURE_UNIT_SENSOR_BARO,
    "gps": mavlink.FAILURE_UNIT_SENSOR_GPS,
    "rangefinder": mavlink.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR,
    "accel": mavlink.FAILURE_UNIT_SENSOR_ACCEL,
    "gyro": mavlink.FAILURE_UNIT_SENSOR_GYRO,
    "mag": mavlink.FAILURE_UNIT_SENSOR_MAG,
}
TYPES = ("ok", "off", "stuck", "garbage", "wrong", "slow", "delayed", "intermittent")  # FAILURE_TYPE 0..7


def add_arguments(ap) -> None:
    ap.add_argument("sensor", choices=sorted(SENSORS), help="the sensor to fail")
    ap.add_argument("type", choices=TYPES, help="the failure type (ok clears it)")
    cli_support.add_vehicle_options(ap, timeout_s=10.0)
    cli_support.add_json_option(ap)


def run(ctx: Context) -> Result:
    args = ctx.args
    unit, kind = SENSORS[args.sensor], TYPES.index(args.type)
    ctx.vehicle().command(mavlink.MAV_CMD_INJECT_FAILURE, unit, kind, 0)
    data = {"sensor": args.sensor, "type": args.type, "failure_unit": unit, "failure_type": kind}
    return Result(data, f"{args.sensor} {args.type}: accepted")


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
