"""Read a vtol-sitl ``.tlog`` into numpy arrays on one clock: vehicle time in seconds.

The autopilot stamps every logged message with its epoch plus *vehicle* time (DESIGN.md section 6), so the
tlog timestamps are one clock for everything; the epoch is recovered from ALTITUDE's ``time_usec`` (vehicle
time in µs). Series, each a dict of equal-length arrays with ``t``:

- ``est``    LOCAL_POSITION_NED: the Kalman estimate, ``alt`` (m, up) and ``climb`` (m/s, up)
- ``ref``    POSITION_TARGET_LOCAL_NED: the controller's reference ``alt``, ``climb``, ``accel``
- ``truth``  SIM_STATE from the simulator: true ``alt`` above the ground and ``climb`` (SITL only)
- ``baro``   ALTITUDE: ``alt`` = altitude_monotonic, the raw barometric altitude above home
- ``u``      HIL_ACTUATOR_CONTROLS: the motor command ``u`` sent to the simulator
- ``pid``    PID_TUNING: ``accel_cmd``, ``err_alt``, ``ff``, ``p``, ``i``, ``d`` (m/s², m)
- ``estst``  ESTIMATOR_STATUS: ``ratio`` (innovation test ratio), ``innov`` (m), ``std`` (m), ``valid``
- ``landed`` EXTENDED_SYS_STATE: ``state`` (MAV_LANDED_STATE)
- ``hb``     HEARTBEAT of the vehicle: ``armed``, ``mode``

plus ``texts`` (STATUSTEXT), ``commands`` (COMMAND_LONG/INT received, with the vehicle's ACK result),
``params`` (the last PARAM_VALUE of each name, if any were exchanged) and ``mission`` (:class:`MissionLog`: the
last mission transferred, MISSION_ITEM_REACHED and the changes of MISSION_CURRENT).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import tlogframes

SIM_SYSID = 250  # the simulator's MAVLink system id
VEHICLE_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
ALTITUDE_COMMANDS = (
    mavlink.MAV_CMD_NAV_LAND,
    mavlink.MAV_CMD_DO_CHANGE_ALTITUDE,
    mavlink.MAV_CMD_DO_REPOSITION,
    mavlink.MAV_CMD_DO_SET_MODE,
    mavlink.MAV_CMD_NAV_TAKEOFF,
)

MISSION_TRANSFER = ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CLEAR_ALL")

# Vehicle defaults used when the log holds no PARAM_VALUE (the autopilot's documented parameter table).
DEFAULT_PARAMS = {"VEH_MASS": 2.5, "VEH_KU": 30.0, "THR_MAX_G": 3.0, "TKOFF_ALT": 10.0}
G_MPS2 = 9.81  # gravity as the autopilot's model has it (gcs_scripts imports no autopilot; a test holds them equal)


@dataclass
class Command:
    t: float
    command: int
    params: tuple
    result: int | None = None  # MAV_RESULT of the vehicle's ACK, None if no ACK was logged
    ack_t: float = math.nan


@dataclass
class MissionLog:
    """The mission events of a tlog, on vehicle time: ``transfers`` [(t, {seq: MISSION_ITEM_INT})], one per
    upload or download (its MISSION_COUNT's time), ``reached`` [(t, seq)] and ``current``
    [(t, seq, total, mission_state)] at each change."""

    transfers: list[tuple[float, dict[int, object]]] = field(default_factory=list)
    replaced_t: list[float] = field(default_factory=list)  # a ground station's COUNT or CLEAR_ALL: a new mission
    reached: list[tuple[float, int]] = field(default_factory=list)
    current: list[tuple[float, int, int, int]] = field(default_factory=list)

    @property
    def items(self) -> dict[int, object]:
        """The items of the last transfer."""
        return self.transfers[-1][1] if self.transfers else {}

    def items_at(self, t: float) -> dict[int, object]:
        """The items of the last transfer before ``t`` (the mission being flown then)."""
        before = [items for tt, items in self.transfers if tt <= t]
        return before[-1] if before else {}

    def shift(self, epoch: float) -> None:
        """Every time minus ``epoch`` (the log clock to vehicle time)."""
        self.transfers = [(t - epoch, items) for t, items in self.transfers]
        self.replaced_t = [t - epoch for t in self.replaced_t]
        self.reached = [(t - epoch, s) for t, s in self.reached]
        self.current = [(t - epoch, s, n, st) for t, s, n, st in self.current]


@dataclass
class FlightLog:
    path: Path
    sysid: int | None
    series: dict[str, dict[str, np.ndarray]]
    texts: list[tuple[float, str]] = field(default_factory=list)
    commands: list[Command] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    mission: MissionLog = field(default_factory=MissionLog)

    def has(self, name: str) -> bool:
        s = self.series.get(name)
        return s is not None and len(s["t"]) > 0

    def __getitem__(self, name: str) -> dict[str, np.ndarray]:
        return self.series[name]

    def param(self, name: str) -> float:
        return self.params.get(name, DEFAULT_PARAMS.get(name, math.nan))

    @property
    def t_span(self) -> tuple[float, float]:
        ts = [s["t"] for s in self.series.values() if len(s["t"])]
        if not ts:
            return (0.0, 0.0)
        return (min(float(t[0]) for t in ts), max(float(t[-1]) for t in ts))


class LogError(ValueError):
    """The file is not a tlog of a vtol-sitl vehicle (or holds none of the messages needed)."""


def _finish(rows: dict[str, list], t_key: str = "t") -> dict[str, np.ndarray]:
    out = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
    t = out[t_key]
    if len(t) == 0:
        return out
    # The same message can be logged twice for one instant (the log stream and the GCS stream): keep the first.
    order = np.argsort(t, kind="stable")
    t_sorted = t[order]
    keep = np.ones(len(t_sorted), dtype=bool)
    keep[1:] = np.diff(t_sorted) > 0
    idx = order[keep]
    return {k: v[idx] for k, v in out.items()}


def read_tlog(path: str | Path) -> FlightLog:
    path = Path(path)
    if not path.is_file():
        raise LogError(f"{path}: no such file")
    reader = _TlogReader()
    try:
        reader.read_frames(tlogframes.index(path.read_bytes()))
    except tlogframes.Irregular:  # not a clean run of records: pymavlink resynchronises, message by message
        reader = _TlogReader()
        try:
            read_messages(path, reader.feed)
        except Exception as exc:  # pymavlink raises plain exceptions on bytes that are not MAVLink
            raise LogError(f"{path}: not a MAVLink .tlog (pymavlink: {type(exc).__name__})") from None
    if reader.n == 0 or reader.sysid is None:
        raise LogError(f"{path}: no vehicle messages (not a vtol-sitl .tlog?)")
    return reader.flight_log(path)


def read_messages(path: Path, feed) -> None:
    """Every message of the tlog, decoded by pymavlink, to ``feed`` (BAD_DATA too)."""
    for msg in tlogframes.by_pymavlink(path):
        feed(msg)


def empty_rows() -> dict[str, dict[str, list]]:
    """Every series a :class:`FlightLog` has, empty (truth above sea level, as SIM_STATE carries it)."""
    return {
        "est": {"t": [], "alt": [], "climb": []},
        "ref": {"t": [], "alt": [], "climb": [], "accel": []},
        "truth": {"t": [], "alt_amsl": [], "climb": []},
        "baro": {"t": [], "alt": []},
        "u": {"t": [], "u": []},
        "pid": {"t": [], "accel_cmd": [], "err_alt": [], "ff": [], "p": [], "i": [], "d": []},
        "estst": {"t": [], "ratio": [], "innov": [], "std": [], "valid": []},
        "landed": {"t": [], "state": []},
        "hb": {"t": [], "armed": [], "mode": []},
    }


# The vehicle's series: message → (series, its values from the message). Each works on one pymavlink message and
# on a message type's columns alike (arrays, an array field indexed by element first: see _Columns).
VEHICLE_SERIES = {
    "LOCAL_POSITION_NED": ("est", lambda m: {"alt": -m.z, "climb": -m.vz}),
    "POSITION_TARGET_LOCAL_NED": ("ref", lambda m: {"alt": -m.z, "climb": -m.vz, "accel": -m.afz}),
    "ALTITUDE": ("baro", lambda m: {"alt": m.altitude_monotonic}),
    "HIL_ACTUATOR_CONTROLS": ("u", lambda m: {"u": m.controls[0]}),
    "PID_TUNING": (
        "pid",
        lambda m: {"accel_cmd": m.desired, "err_alt": m.achieved, "ff": m.FF, "p": m.P, "i": m.I, "d": m.D},
    ),
    "ESTIMATOR_STATUS": (
        "estst",
        lambda m: {
            "ratio": m.pos_vert_ratio,
            "innov": m.vel_ratio,
            "std": m.pos_vert_accuracy,
            "valid": (m.flags & mavlink.ESTIMATOR_POS_VERT_ABS) != 0,
        },
    ),
    "EXTENDED_SYS_STATE": ("landed", lambda m: {"state": m.landed_state}),
    "HEARTBEAT": (
        "hb",
        lambda m: {"armed": (m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) != 0, "mode": m.custom_mode},
    ),
}
# Read message by message even from the columns: the events, few, whose meaning depends on what came before.
EVENTS = ("COMMAND_LONG", "COMMAND_INT", *MISSION_TRANSFER, "HEARTBEAT", "STATUSTEXT", "COMMAND_ACK")
EVENTS += ("PARAM_VALUE", "MISSION_ITEM_REACHED", "MISSION_CURRENT")


class _Columns:
    """A message type's fields as attributes, one array each; an array field's element first (``controls[0]``
    is every message's first control, as ``msg.controls[0]`` is one message's)."""

    def __init__(self, fields: np.ndarray) -> None:
        self._fields = fields

    def __getattr__(self, name: str) -> np.ndarray:
        col = self._fields[name]
        return col.T if col.ndim > 1 else col


class _TlogReader:
    """The series and events of a tlog as its messages are fed, on the log's clock until :meth:`flight_log`.
    :meth:`read_frames` fills the same from a tlog's frames: the vehicle's series and the truth as columns, the
    rest fed message by message."""

    def __init__(self) -> None:
        self.rows: dict[str, dict[str, Any]] = empty_rows()
        self.truth_vehicle: dict[str, Any] = {"t": [], "alt_amsl": [], "climb": []}  # as forwarded: a fallback
        self.texts: list[tuple[float, str]] = []
        self.commands: list[Command] = []
        self.params: dict[str, float] = {}
        self.epochs: list[float] = []
        self.mission = MissionLog()
        self.sysid: int | None = None
        self.n = 0
        self.series_too = True  # feed() fills the vehicle's series (read_frames fills them from columns)
        self._vehicle = {
            "STATUSTEXT": self._statustext,
            "COMMAND_ACK": self._command_ack,
            "PARAM_VALUE": self._param_value,
            "MISSION_ITEM_REACHED": self._item_reached,
            "MISSION_CURRENT": self._mission_current,
        }

    def feed(self, msg) -> None:
        """One message: truth from any source, commands to the vehicle, mission transfers, then the vehicle's own
        messages (the first vehicle heartbeat names the vehicle)."""
        self.n += 1
        typ = msg.get_type()
        if typ == "BAD_DATA":
            return
        ts = msg._timestamp
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if typ == "SIM_STATE":
            if self.series_too:
                self._sim_state(msg, ts, src)
        elif typ in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg, ts, typ)
        elif typ in MISSION_TRANSFER and msg.mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
            self._mission_transfer(msg, ts, typ)
        else:
            if (
                self.sysid is None
                and typ == "HEARTBEAT"
                and comp == VEHICLE_COMPID
                and msg.type != mavlink.MAV_TYPE_GCS
                and src != SIM_SYSID
            ):
                self.sysid = src
            if self.sysid is None or src != self.sysid or comp != VEHICLE_COMPID:
                return
            handler = self._vehicle.get(typ)
            if handler is not None:
                handler(msg, ts)
            elif self.series_too and typ in VEHICLE_SERIES:
                self._series(typ, msg, ts)

    def read_frames(self, frames: tlogframes.Frames) -> None:
        """The events message by message in file order (pymavlink decodes them), then the series as columns."""
        self.series_too = False
        first_vehicle = len(frames)
        for k, msg in tlogframes.decoded(frames, EVENTS):
            had = self.sysid
            self.feed(msg)
            if had is None and self.sysid is not None:
                first_vehicle = k
        self.n = len(frames)
        rows, fields = tlogframes.columns(frames, "SIM_STATE", frames.where("SIM_STATE"))
        sim = frames.src[rows] == SIM_SYSID
        for target, sel in ((self.rows["truth"], sim), (self.truth_vehicle, ~sim)):
            target.update(t=frames.t[rows][sel], alt_amsl=fields["alt"][sel], climb=-fields["vd"][sel])
        for typ, (series, values) in VEHICLE_SERIES.items():
            k = frames.where(typ)
            k = k[(k >= first_vehicle) & (frames.src[k] == self.sysid) & (frames.comp[k] == VEHICLE_COMPID)]
            rows, fields = tlogframes.columns(frames, typ, k)
            self.rows[series] = {"t": frames.t[rows], **values(_Columns(fields))}
            if typ == "ALTITUDE":
                self.epochs = list(frames.t[rows] - fields["time_usec"] / 1e6)

    def _series(self, typ: str, msg, ts: float) -> None:
        series, values = VEHICLE_SERIES[typ]
        r = self.rows[series]
        r["t"].append(ts)
        for key, value in values(msg).items():
            r[key].append(value)
        if typ == "ALTITUDE":
            self.epochs.append(ts - msg.time_usec / 1e6)

    # -- from any source ----------------------------------------------------------------------------------

    def _sim_state(self, msg, ts: float, src: int) -> None:
        target = self.rows["truth"] if src == SIM_SYSID else self.truth_vehicle
        target["t"].append(ts)
        target["alt_amsl"].append(msg.alt)
        target["climb"].append(-msg.vd)

    def _command(self, msg, ts: float, typ: str) -> None:
        if self.sysid is None or msg.target_system in (0, self.sysid):
            p = (
                (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
                if typ == "COMMAND_INT"
                else (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            )
            self.commands.append(Command(ts, msg.command, p))

    def _mission_transfer(self, msg, ts: float, typ: str) -> None:
        mission = self.mission
        if typ in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if mission.transfers:
                mission.transfers[-1][1][msg.seq] = msg
            return
        if msg.get_srcSystem() != self.sysid:  # a ground station's COUNT or CLEAR_ALL: a new mission, or none
            mission.replaced_t.append(ts)
        if typ == "MISSION_COUNT":
            mission.transfers.append((ts, {}))  # a new transfer, upload or download

    # -- the vehicle's own ---------------------------------------------------------------------------------

    def _statustext(self, msg, ts: float) -> None:
        self.texts.append((ts, msg.text))

    def _command_ack(self, msg, ts: float) -> None:
        for cmd in reversed(self.commands):
            if cmd.command == msg.command and cmd.result is None:
                cmd.result, cmd.ack_t = msg.result, ts
                break

    def _param_value(self, msg, _ts: float) -> None:
        self.params[msg.param_id] = msg.param_value

    def _item_reached(self, msg, ts: float) -> None:
        reached = self.mission.reached
        if not reached or reached[-1] != (ts, msg.seq):  # logged once per stream
            reached.append((ts, msg.seq))

    def _mission_current(self, msg, ts: float) -> None:
        row = (ts, msg.seq, msg.total, getattr(msg, "mission_state", 0))
        current = self.mission.current
        if not current or current[-1][1:] != row[1:]:
            current.append(row)

    # -- the result -----------------------------------------------------------------------------------------

    def flight_log(self, path: Path) -> FlightLog:
        """Everything on vehicle time (the epoch from ALTITUDE's ``time_usec``), truth above the ground."""
        rows = self.rows
        est_t = rows["est"]["t"]
        epoch = float(np.median(self.epochs)) if len(self.epochs) else (float(est_t[0]) if len(est_t) else 0.0)
        if not len(rows["truth"]["t"]) and len(self.truth_vehicle["t"]):
            rows["truth"] = self.truth_vehicle
        for r in rows.values():
            r["t"] = np.asarray(r["t"], dtype=float) - epoch
        series = {name: _finish(r) for name, r in rows.items()}
        tr = series["truth"]
        # SIM_STATE carries altitude above sea level; the ground is the lowest the vehicle ever was (z >= 0).
        ground = float(np.min(tr["alt_amsl"])) if len(tr["t"]) else 0.0
        tr["alt"] = tr["alt_amsl"] - ground
        for cmd in self.commands:
            cmd.t -= epoch
            cmd.ack_t -= epoch
        self.mission.shift(epoch)
        texts = [(t - epoch, s) for t, s in self.texts]
        return FlightLog(path, self.sysid, series, texts, self.commands, self.params, self.mission)
