"""pymavlink's MAVLink 2 ardupilotmega dialect (common plus PID_TUNING etc.), and what it lacks.

PROTOCOL_VERSION (id 300) is not in pymavlink's generated dialects; its id and CRC_EXTRA are named here once.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported: MAVLink 2 framing

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

MAV = mavlink

PROTOCOL_VERSION_ID = 300
PROTOCOL_VERSION_CRC_EXTRA = 217  # from the message definition in common.xml (MAVLink spec, "CRC_EXTRA")

# CRC_EXTRA by message id, every message we may send or renumber
CRC_EXTRA: dict[int, int] = {mid: cls.crc_extra for mid, cls in mavlink.mavlink_map.items()} | {
    PROTOCOL_VERSION_ID: PROTOCOL_VERSION_CRC_EXTRA
}


def msg_id(name: str) -> int | None:
    """The id of message ``name`` (``"HEARTBEAT"``: 0), or None for a name the dialect does not have."""
    if name == "PROTOCOL_VERSION":
        return PROTOCOL_VERSION_ID
    return getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)


def msg_name(mid: int) -> str | None:
    """The name of message id ``mid``, or None for an id the dialect does not have."""
    if mid == PROTOCOL_VERSION_ID:
        return "PROTOCOL_VERSION"
    cls = mavlink.mavlink_map.get(mid)
    return cls.msgname if cls is not None else None


def codec(sysid: int, compid: int = mavlink.MAV_COMP_ID_AUTOPILOT1) -> mavlink.MAVLink:
    """A MAVLink 2 packer/parser with our identity; robust parsing turns bad bytes into BAD_DATA, never raises."""
    m = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    m.robust_parsing = True
    return m


def parse_all(parser: mavlink.MAVLink, data: bytes) -> list:
    """Every valid message in ``data``; corrupt or truncated frames are skipped (and counted by the parser)."""
    try:
        msgs = parser.parse_buffer(data)
    except Exception:  # pymavlink raises on some malformed payloads even with robust parsing
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        parser.have_prefix_error = False
        return []
    if not msgs:
        return []
    return [m for m in msgs if m.get_type() != "BAD_DATA"]
