"""The instance's parameter file: its name in the state dir, its format and the JSON document it holds.

    {"format": "vtol-sitl-params", "version": 1, "values": {NAME: value, ...}}

The autopilot's :class:`~autopilot.shell.param_service.ParamStore` writes and reads it (atomically, keeping only
values that differ from the table's defaults); ``vtol-sweep``'s SITL runs write it before the autopilot starts,
as values a ground station had set would be. One copy of the layout, so the two cannot drift.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

PARAM_FILE_NAME = "params.json"
PARAM_FILE_FORMAT = "vtol-sitl-params"
PARAM_FILE_VERSION = 1


def param_document(values: Mapping[str, float]) -> dict[str, Any]:
    """The file's document holding ``values``, sorted by name (a stable file to diff)."""
    return {"format": PARAM_FILE_FORMAT, "version": PARAM_FILE_VERSION, "values": dict(sorted(values.items()))}


def document_values(doc: Mapping[str, Any]) -> dict[str, Any] | None:
    """The ``values`` table of a parameter file's document, unchecked; None when it has none."""
    values = doc.get("values")
    return values if isinstance(values, dict) else None
