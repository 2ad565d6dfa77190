"""Mission files: QGroundControl's ``.plan`` (JSON) and the ``QGC WPL 110`` text format of MAVProxy's ``wp save``.

A mission is a list of :class:`MissionItem`, the fields of MISSION_ITEM_INT (common.xml) by name, seq 0 the home
position as ArduPilot keeps it (MAVLink mission protocol, services/mission.md: ArduPilot's item 0 is home).
x/y are degrees × 1e7 in the global frames and the raw param5/param6 otherwise; z is metres in the item's frame.

``.plan`` (QGroundControl's MissionController / MissionItem JSON, version 2): only ``SimpleItem`` entries of
``mission.items`` are read; a ``ComplexItem`` (survey, corridor, structure scan) is refused, geofence and rally
content is ignored with a warning. ``plannedHomePosition`` [lat, lon, alt AMSL] becomes seq 0. Each item has
``params`` [param1..param4, lat, lon, alt] (null for NaN) and a ``doJumpId``; a DO_JUMP's param1 in the file is
the ``doJumpId`` of its target, which QGroundControl turns into that item's sequence number when it loads the
plan: so does :func:`read_plan`, and :func:`write_plan` writes each item's seq as its doJumpId.

``QGC WPL 110`` (pymavlink's mavwp, used by MAVProxy's ``wp load/save``): a header line, then one line per item,
line 0 home: ``seq current frame command param1 param2 param3 param4 x y z autocontinue``, whitespace separated
(written tab separated), x/y in degrees for every frame; ``#`` lines are comments. As mavwp does, items are
numbered by their order in the file, and a home line with command 0 (Mission Planner's) is read as a waypoint.

Errors are :class:`MissionFileError`, one line naming the file, the line or item, and what is wrong.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, make_dataclass, replace
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

WPL_HEADER = "QGC WPL 110"
PLAN_SUFFIXES = (".plan",)
GLOBAL_FRAMES = frozenset(
    (
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    )
)
DEG_E7 = 1e7
# QGroundControl's AltitudeMode values in a SimpleItem (QGroundControl.h: relative 1, absolute (AMSL) 2).
QGC_ALT_MODE = {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: 1, mavlink.MAV_FRAME_GLOBAL: 2}
QGC_FIRMWARE_ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
QGC_VEHICLE_QUAD = mavlink.MAV_TYPE_QUADROTOR


class MissionFileError(ValueError):
    """A mission file that cannot be read or written: ``path``, ``where`` (``line 3``, ``item 2``, or empty)."""

    def __init__(self, path: str | Path, where: str, what: str) -> None:
        self.path, self.where, self.what = str(path), where, what
        super().__init__(f"{path}: {where + ': ' if where else ''}{what}")


def _wire_fields() -> list[tuple]:
    """MISSION_ITEM_INT's fields after the target ids, typed as its definition types them (float or integer):
    the message itself is the one statement of what a mission item holds."""
    msg = mavlink.MAVLink_mission_item_int_message
    out: list[tuple] = []
    for name, ftype in zip(msg.fieldnames, msg.fieldtypes, strict=True):
        if name in ("target_system", "target_component"):
            continue
        kind = float if ftype == "float" else int
        if name in ("seq", "frame", "command"):
            out.append((name, kind))
        else:
            out.append((name, kind, field(default=kind(1 if name == "autocontinue" else 0))))
    return out


_MissionItemFields = make_dataclass("_MissionItemFields", _wire_fields(), frozen=True)


class MissionItem(_MissionItemFields):
    """One mission item: MISSION_ITEM_INT's fields by name (seq, frame, command, current, autocontinue = 1,
    param1..param4, x/y: degE7 in the global frames, z: m, mission_type), all but the first three defaulting to 0."""

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)

    def same_as(self, other: MissionItem, tol: float = 1e-4) -> bool:
        """Equal field by field, floats within ``tol`` (the wire carries float32), NaN equal to NaN."""
        for name, mine in asdict(self).items():
            theirs = getattr(other, name)
            if isinstance(mine, float) or isinstance(theirs, float):
                a, b = float(mine), float(theirs)
                if not ((math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=tol, abs_tol=tol)):
                    return False
            elif mine != theirs:
                return False
        return True


@dataclass
class Mission:
    """What a file held: the items (seq 0 home) and warnings about what was ignored."""

    items: list[MissionItem]
    warnings: list[str] = field(default_factory=list)


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.replace("MAV_CMD_", "") if entry is not None else str(command)


def frame_name(frame: int) -> str:
    entry = mavlink.enums["MAV_FRAME"].get(frame)
    return entry.name.replace("MAV_FRAME_", "") if entry is not None else str(frame)


def home_item(lat_deg: float, lon_deg: float, alt_amsl_m: float) -> MissionItem:
    """Seq 0 as ArduPilot keeps it: a waypoint in the GLOBAL frame (altitude AMSL)."""
    return MissionItem(
        0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, x=to_int(lat_deg), y=to_int(lon_deg), z=alt_amsl_m
    )


def to_int(deg: float) -> int:
    return int(round(deg * DEG_E7))


def _xy_from_file(frame: int, value: float) -> int:
    if not math.isfinite(value):
        return 0
    return to_int(value) if frame in GLOBAL_FRAMES else int(round(value))


def _xy_to_file(frame: int, value: int) -> float:
    return value / DEG_E7 if frame in GLOBAL_FRAMES else float(value)


def renumber(items: list[MissionItem]) -> list[MissionItem]:
    return [replace(item, seq=i) for i, item in enumerate(items)]


# -- QGC WPL 110 ------------------------------------------------------------------------------------------
WPL_FIELDS = tuple("seq current frame command param1 param2 param3 param4 x y z autocontinue".split())  # mavwp's order


def read_waypoints(path: str | Path) -> Mission:
    path = Path(path)
    lines = _read_text(path).splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        first = lines[0].strip()[:40] if lines else ""
        raise MissionFileError(path, "line 1", f"not a {WPL_HEADER} file (first line {first!r})")
    items: list[MissionItem] = []
    for number, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        values = line.split()
        if len(values) != len(WPL_FIELDS):
            raise MissionFileError(path, f"line {number}", f"{len(values)} values, a {WPL_HEADER} item has 12")
        parsed: dict[str, float] = {}
        for name, text in zip(WPL_FIELDS, values, strict=True):
            try:
                parsed[name] = float(text)
            except ValueError:
                raise MissionFileError(path, f"line {number}", f"{name} {text!r} is not a number") from None
        for name in ("seq", "current", "frame", "command", "autocontinue"):
            if not parsed[name].is_integer() or parsed[name] < 0:
                raise MissionFileError(
                    path, f"line {number}", f"{name} {values[WPL_FIELDS.index(name)]!r} is not a whole number >= 0"
                )
        frame, command = int(parsed["frame"]), int(parsed["command"])
        if not items and command == 0:
            command = mavlink.MAV_CMD_NAV_WAYPOINT  # Mission Planner's home line (mavwp reads it so)
        items.append(
            MissionItem(
                seq=len(items),
                frame=frame,
                command=command,
                current=int(parsed["current"]),
                autocontinue=int(parsed["autocontinue"]),
                param1=parsed["param1"],
                param2=parsed["param2"],
                param3=parsed["param3"],
                param4=parsed["param4"],
                x=_xy_from_file(frame, parsed["x"]),
                y=_xy_from_file(frame, parsed["y"]),
                z=parsed["z"],
            )
        )
    if not items:
        raise MissionFileError(path, "", "no items (line 2 should be the home position)")
    return Mission(items)


def _num(value: float) -> str:
    return repr(float(value)) if not float(value).is_integer() else f"{value:.1f}"


def format_waypoints(items: list[MissionItem]) -> str:
    lines = [WPL_HEADER]
    for it in renumber(items):
        x, y = _xy_to_file(it.frame, it.x), _xy_to_file(it.frame, it.y)
        xy = (f"{x:.7f}", f"{y:.7f}") if it.frame in GLOBAL_FRAMES else (_num(x), _num(y))
        values = (
            str(it.seq), str(it.current), str(it.frame), str(it.command),
            *(_num(p) for p in it.params), *xy, _num(it.z), str(it.autocontinue),
        )  # fmt: skip
        lines.append("\t".join(values))
    return "\n".join(lines) + "\n"


def write_waypoints(path: str | Path, items: list[MissionItem]) -> None:
    _write_text(Path(path), format_waypoints(items))


# -- QGroundControl .plan ---------------------------------------------------------------------------------
def read_plan(path: str | Path) -> Mission:
    path = Path(path)
    text = _read_text(path)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(path, f"line {exc.lineno}", f"not JSON: {exc.msg}") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(path, "", 'not a QGroundControl plan (no "fileType": "Plan")')
    warnings = _ignored_parts(path, doc)
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise MissionFileError(path, "", 'no "mission" with a list of "items"')
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3 and all(isinstance(v, (int, float)) for v in home)):
        raise MissionFileError(path, "", '"plannedHomePosition" must be [lat, lon, alt]')
    items = [home_item(*(float(v) for v in home))]
    jump_ids: dict[int, int] = {}
    for index, obj in enumerate(mission["items"], start=1):
        item, jump_id = _plan_item(path, index, obj, seq=len(items))
        if jump_id is not None:
            jump_ids.setdefault(jump_id, item.seq)
        items.append(item)
    # DO_JUMP's param1 names a doJumpId; QGroundControl's MissionController maps it to the target's seq at load.
    for k, item in enumerate(items):
        if item.command == mavlink.MAV_CMD_DO_JUMP:
            target = jump_ids.get(int(item.param1))
            if target is None:
                raise MissionFileError(path, f"item {k}", f"DO_JUMP to doJumpId {item.param1:g}: no item has it")
            items[k] = replace(item, param1=float(target))
    return Mission(items, warnings)


def _ignored_parts(path: Path, doc: dict) -> list[str]:
    warnings = []
    fence = doc.get("geoFence") or {}
    if isinstance(fence, dict) and (fence.get("polygons") or fence.get("circles")):
        warnings.append(f"{path}: geoFence ignored (this vehicle flies the mission items only)")
    rally = doc.get("rallyPoints") or {}
    if isinstance(rally, dict) and rally.get("points"):
        warnings.append(f"{path}: rallyPoints ignored (this vehicle flies the mission items only)")
    return warnings


def _plan_item(path: Path, index: int, obj: object, seq: int) -> tuple[MissionItem, int | None]:
    where = f"item {index}"
    if not isinstance(obj, dict):
        raise MissionFileError(path, where, "not a JSON object")
    kind = obj.get("type")
    if kind == "ComplexItem":
        name = obj.get("complexItemType", "?")
        raise MissionFileError(path, where, f"ComplexItem ({name}) is not supported: use simple items only")
    if kind != "SimpleItem":
        raise MissionFileError(path, where, f"unknown item type {kind!r} (SimpleItem expected)")
    for key in ("command", "frame"):
        if not isinstance(obj.get(key), int) or isinstance(obj.get(key), bool):
            raise MissionFileError(path, where, f'"{key}" must be an integer')
    params = obj.get("params")
    if not (isinstance(params, list) and len(params) == 7):
        raise MissionFileError(path, where, '"params" must be a list of 7 values')
    values = []
    for k, v in enumerate(params, start=1):
        if v is None:
            values.append(math.nan)  # QGroundControl writes NaN as null
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            values.append(float(v))
        else:
            raise MissionFileError(path, where, f"param{k} {v!r} is not a number")
    auto = obj.get("autoContinue", True)
    if not isinstance(auto, bool):
        raise MissionFileError(path, where, '"autoContinue" must be true or false')
    jump_id = obj.get("doJumpId")
    if jump_id is not None and not isinstance(jump_id, int):
        raise MissionFileError(path, where, '"doJumpId" must be an integer')
    frame = obj["frame"]
    if frame in GLOBAL_FRAMES and math.isnan(values[6]):
        # QGroundControl's "calculated above terrain" mode (AltitudeMode 3) leaves the altitude to upload time
        raise MissionFileError(path, where, "no altitude (param7 null): give the item a relative or AMSL altitude")
    item = MissionItem(
        seq=seq,
        frame=frame,
        command=obj["command"],
        autocontinue=int(auto),
        param1=values[0],
        param2=values[1],
        param3=values[2],
        param4=values[3],
        x=_xy_from_file(frame, values[4]),
        y=_xy_from_file(frame, values[5]),
        z=values[6] if math.isfinite(values[6]) else 0.0,
    )
    return item, jump_id


def plan_document(items: list[MissionItem]) -> dict:
    """The ``.plan`` JSON of ``items`` (seq 0 home)."""
    if not items:
        raise ValueError("a plan needs at least the home item")
    items = renumber(items)
    home = items[0]
    out = []
    for it in items[1:]:
        entry: dict = {
            "autoContinue": bool(it.autocontinue),
            "command": it.command,
            "doJumpId": it.seq,
            "frame": it.frame,
            "params": [
                *(p if math.isfinite(p) else None for p in it.params),  # QGroundControl writes NaN as null
                _xy_to_file(it.frame, it.x),
                _xy_to_file(it.frame, it.y),
                it.z,
            ],
            "type": "SimpleItem",
        }
        if it.frame in QGC_ALT_MODE:
            entry.update(AMSLAltAboveTerrain=None, Altitude=it.z, AltitudeMode=QGC_ALT_MODE[it.frame])
        out.append(entry)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "vtol-gcs",
        "mission": {
            "cruiseSpeed": 15,
            "firmwareType": QGC_FIRMWARE_ARDUPILOT,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": 5,
            "items": out,
            "plannedHomePosition": [home.x / DEG_E7, home.y / DEG_E7, home.z],
            "vehicleType": QGC_VEHICLE_QUAD,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_plan(path: str | Path, items: list[MissionItem]) -> None:
    _write_text(Path(path), json.dumps(plan_document(items), indent=4) + "\n")


# -- either format ----------------------------------------------------------------------------------------
def read_mission(path: str | Path) -> Mission:
    """A ``.plan`` or a ``QGC WPL 110`` file, told apart by content (a plan is JSON)."""
    path = Path(path)
    text = _read_text(path)
    if text.lstrip().startswith("{"):
        return read_plan(path)
    return read_waypoints(path)


def write_mission(path: str | Path, items: list[MissionItem]) -> None:
    """By suffix: ``.plan`` as QGroundControl's JSON, anything else as ``QGC WPL 110``."""
    path = Path(path)
    if path.suffix.lower() in PLAN_SUFFIXES:
        write_plan(path, items)
    else:
        write_waypoints(path, items)


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionFileError(path, "", "no such file") from None
    except UnicodeDecodeError:
        raise MissionFileError(path, "", "not a text file") from None
    except OSError as exc:
        raise MissionFileError(path, "", exc.strerror or str(exc)) from None


def _write_text(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MissionFileError(path, "", f"cannot write: {exc.strerror or exc}") from None
