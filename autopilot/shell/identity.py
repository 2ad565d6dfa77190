"""Who the vehicle says it is on the ground-station link (DESIGN.md section 5, "Identity").

``arducopter`` (the default) makes QGroundControl load its ArduCopter plugin: it picks that plugin for HEARTBEAT
``autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA`` with a multirotor ``type`` (QGC ``FirmwarePluginManager``; every
``MAV_TYPE_VTOL_*`` would get the ArduPlane plugin, whose modes differ, so the type stays QUADROTOR).
``generic`` keeps what the vehicle sent before there was a choice: ``MAV_AUTOPILOT_GENERIC``, ACTIVE whenever
armed, and the same AUTOPILOT_VERSION.

Here: the identity itself, the HEARTBEAT ``autopilot`` value, the AUTOPILOT_VERSION capability bits (what is
served, from the composition root) and the firmware-type byte. ``telemetry.system_status`` holds the two
``system_status`` rules.
"""

from __future__ import annotations

from enum import StrEnum

from autopilot.core.errors import ConfigError
from autopilot.wire.dialect import MAV


class Identity(StrEnum):
    """``--identity``: the autopilot family the vehicle presents itself as."""

    ARDUCOPTER = "arducopter"
    GENERIC = "generic"

    @property
    def mav_autopilot(self) -> int:
        """HEARTBEAT.autopilot (MAV_AUTOPILOT)."""
        return MAV.MAV_AUTOPILOT_ARDUPILOTMEGA if self is Identity.ARDUCOPTER else MAV.MAV_AUTOPILOT_GENERIC

    @property
    def firmware_type(self) -> int:
        """The FIRMWARE_VERSION_TYPE in the low byte of AUTOPILOT_VERSION.flight_sw_version.

        ArduCopter: DEV. With OFFICIAL, QGroundControl's ArduPilot plugin compares the version with the latest
        ArduPilot release it looks up online and tells the user to upgrade (issue 12). Generic: OFFICIAL, as
        before."""
        return MAV.FIRMWARE_VERSION_TYPE_DEV if self is Identity.ARDUCOPTER else MAV.FIRMWARE_VERSION_TYPE_OFFICIAL


DEFAULT_IDENTITY = Identity.ARDUCOPTER
IDENTITY_NAMES = tuple(i.value for i in Identity)

# AUTOPILOT_VERSION vendor_id / product_id under the ArduCopter identity: fixed, made up ("VT", "OL": the high
# half of the uid), never a real board's USB ids.
VENDOR_ID = 0x5654
PRODUCT_ID = 0x4F4C


def parse_identity(text: str) -> Identity:
    """``--identity`` from the command line; a one-line ConfigError for anything else."""
    try:
        return Identity(text.strip().lower())
    except ValueError:
        raise ConfigError(f"--identity {text!r}: use {' or '.join(IDENTITY_NAMES)}") from None


# MAV_PROTOCOL_CAPABILITY bits (common.xml, MAV_PROTOCOL_CAPABILITY) for what the shell always serves: MAVLink 2
# framing, COMMAND_INT (commands.py) and SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT for altitude (targets.py).
_SERVED = (
    MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)
# How PARAM_VALUE.param_value carries a value. Every parameter here is REAL32, so the C-cast and the byte-wise
# encodings give the same float; what is declared is the one ArduPilot uses: it sets PARAM_FLOAT (bit 2;
# GCS_MAVLINK::capabilities), which common.xml deprecates in favour of PARAM_ENCODE_C_CAST (bit 17) with the same
# meaning, so both are set under ArduCopter: a reader of either name sees the C-cast encoding, and none sees
# PARAM_ENCODE_BYTEWISE (bit 4, PX4's). Generic keeps the C_CAST bit alone, as before.
_PARAM_ENCODING = {
    Identity.ARDUCOPTER: MAV.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
    Identity.GENERIC: MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
}


# The mission protocol: MISSION_INT (common.xml: set whenever missions are supported). ArduCopter also sets
# MISSION_FLOAT (GCS_MAVLINK_Copter::capabilities), and the legacy MISSION_ITEM / MISSION_REQUEST are served too; no
# MISSION_FENCE or MISSION_RALLY (their lists stay empty).
_MISSION = {
    Identity.ARDUCOPTER: MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
    Identity.GENERIC: MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
}


def capabilities(identity: Identity, *, ftp: bool = False, mission: bool = False) -> int:
    """AUTOPILOT_VERSION.capabilities for what this vehicle serves. ``ftp``: MAVLink FTP (FILE_TRANSFER_PROTOCOL)
    is answered; ``mission``: the mission protocol (see ``_MISSION``). The composition root (vehicle.py) says which
    services exist."""
    caps = _SERVED | _PARAM_ENCODING[identity]
    if ftp:
        caps |= MAV.MAV_PROTOCOL_CAPABILITY_FTP
    if mission:
        caps |= _MISSION[identity]
    return caps
