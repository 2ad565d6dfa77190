"""Who the vehicle says it is on the ground-station link (DESIGN.md section 5, "Identity").

``arducopter`` (the default) makes QGroundControl load its ArduCopter plugin: it picks that plugin for HEARTBEAT
``autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA`` with a multirotor ``type`` (QGC ``FirmwarePluginManager``; every
``MAV_TYPE_VTOL_*`` would get the ArduPlane plugin, whose modes differ, so the type stays QUADROTOR).
``generic`` keeps what the vehicle sent before there was a choice: ``MAV_AUTOPILOT_GENERIC``, ACTIVE whenever
armed, and the same AUTOPILOT_VERSION. ``px4`` makes MAVSDK and QGroundControl treat it as PX4: ``MAV_AUTOPILOT_PX4``,
PX4's custom modes (:data:`~autopilot.core.mode_table.PX4_MODES`), ACTIVE whenever armed (PX4's commander), PX4's
parameter names (:mod:`.param_names`) and AUTOPILOT_VERSION as PX4 fills it (:func:`capabilities`,
:data:`PX4_FLIGHT_SW_VERSION`).

Here: the identity itself, the HEARTBEAT ``autopilot`` value, the AUTOPILOT_VERSION capability bits (what is
served, from the composition root) and the firmware-type byte. ``telemetry.system_status`` holds the two
``system_status`` rules.
"""

from __future__ import annotations

from enum import StrEnum

from autopilot.core.errors import ConfigError
from autopilot.core.mode_table import ARDUCOPTER_MODES, PX4_MODES, ModeTable
from autopilot.wire.dialect import MAV


class Identity(StrEnum):
    """``--identity``: the autopilot family the vehicle presents itself as."""

    ARDUCOPTER = "arducopter"
    GENERIC = "generic"
    PX4 = "px4"

    @property
    def mav_autopilot(self) -> int:
        """HEARTBEAT.autopilot (MAV_AUTOPILOT)."""
        return _AUTOPILOT[self]

    @property
    def modes(self) -> ModeTable:
        """The mode numbers and names ground stations use (generic: ArduCopter's, as before there was a choice)."""
        return PX4_MODES if self is Identity.PX4 else ARDUCOPTER_MODES

    @property
    def firmware_type(self) -> int:
        """The FIRMWARE_VERSION_TYPE in the low byte of AUTOPILOT_VERSION.flight_sw_version.

        ArduCopter: DEV. With OFFICIAL, QGroundControl's ArduPilot plugin compares the version with the latest
        ArduPilot release it looks up online and tells the user to upgrade (issue 12). Generic: OFFICIAL, as
        before. PX4: DEV (see :data:`PX4_FLIGHT_SW_VERSION`)."""
        return MAV.FIRMWARE_VERSION_TYPE_OFFICIAL if self is Identity.GENERIC else MAV.FIRMWARE_VERSION_TYPE_DEV


_AUTOPILOT = {
    Identity.ARDUCOPTER: MAV.MAV_AUTOPILOT_ARDUPILOTMEGA,
    Identity.GENERIC: MAV.MAV_AUTOPILOT_GENERIC,
    Identity.PX4: MAV.MAV_AUTOPILOT_PX4,
}
DEFAULT_IDENTITY = Identity.ARDUCOPTER
# AUTOPILOT_VERSION.flight_sw_version under PX4: the release whose behaviour is played (modes, parameters,
# failsafes) in PX4's layout (major, minor, patch, FIRMWARE_VERSION_TYPE from the high byte down; PX4's
# ``px4_firmware_version`` from its git tag), typed DEV as PX4's own builds between releases are. QGroundControl's
# PX4 plugin warns below its supported 1.4.1; MAVSDK reads the same fields.
PX4_VERSION = (1, 15, 0)
PX4_FLIGHT_SW_VERSION = (
    (PX4_VERSION[0] << 24) | (PX4_VERSION[1] << 16) | (PX4_VERSION[2] << 8) | MAV.FIRMWARE_VERSION_TYPE_DEV
)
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
# How PARAM_VALUE.param_value carries a value. Under ArduCopter and generic every parameter is REAL32, so the
# C-cast and the byte-wise encodings give the same float; what is declared is the one ArduPilot uses: it sets
# PARAM_FLOAT (bit 2; GCS_MAVLINK::capabilities), which common.xml deprecates in favour of PARAM_ENCODE_C_CAST
# (bit 17) with the same meaning, so both are set under ArduCopter: a reader of either name sees the C-cast
# encoding, and none sees PARAM_ENCODE_BYTEWISE (bit 4). Generic keeps the C_CAST bit alone, as before. PX4 sets
# PARAM_ENCODE_BYTEWISE alone (mavlink_messages.cpp, AUTOPILOT_VERSION): its INT32 parameters travel as their four
# bytes in the float field (.param_names), as MAVSDK and QGroundControl then read and write them.
_PARAM_ENCODING = {
    Identity.ARDUCOPTER: MAV.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
    Identity.GENERIC: MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
    Identity.PX4: MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
}


# The mission protocol: MISSION_INT (common.xml: set whenever missions are supported). ArduCopter also sets
# MISSION_FLOAT (GCS_MAVLINK_Copter::capabilities), and the legacy MISSION_ITEM / MISSION_REQUEST are served too, as
# PX4 sets both too; no MISSION_FENCE or MISSION_RALLY (their lists stay empty).
_MISSION = {
    Identity.ARDUCOPTER: MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
    Identity.GENERIC: MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
    Identity.PX4: MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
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
