"""pymavlink codec set-up shared by the shell: the MAVLink 2 ardupilotmega dialect (common plus PID_TUNING), no file or socket of its own."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402  (common + PID_TUNING etc.)

MAV = mavlink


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
