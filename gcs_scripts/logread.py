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

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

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

    def _shift(self, epoch: float) -> None:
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
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", notimestamps=False)
    rows: dict[str, dict[str, list]] = {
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
    truth_vehicle = {"t": [], "alt_amsl": [], "climb": []}  # SIM_STATE as forwarded by the autopilot, a fallback
    texts: list[tuple[float, str]] = []
    commands: list[Command] = []
    params: dict[str, float] = {}
    epochs: list[float] = []
    mission = MissionLog()
    sysid = None
    n = 0
    try:
        while True:
            msg = conn.recv_msg()
            if msg is None:
                break
            n += 1
            typ = msg.get_type()
            if typ == "BAD_DATA":
                continue
            ts = msg._timestamp
            src, comp = msg.get_srcSystem(), msg.get_srcComponent()
            if typ == "SIM_STATE":
                target = rows["truth"] if src == SIM_SYSID else truth_vehicle
                target["t"].append(ts)
                target["alt_amsl"].append(msg.alt)
                target["climb"].append(-msg.vd)
                continue
            if typ in ("COMMAND_LONG", "COMMAND_INT"):
                if sysid is None or msg.target_system in (0, sysid):
                    p = (
                        (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
                        if typ == "COMMAND_INT"
                        else (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
                    )
                    commands.append(Command(ts, msg.command, p))
                continue
            if typ in MISSION_TRANSFER and msg.mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
                if typ in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                    if mission.transfers:
                        mission.transfers[-1][1][msg.seq] = msg
                    continue
                if msg.get_srcSystem() != sysid:  # a ground station's COUNT or CLEAR_ALL: a new mission, or none
                    mission.replaced_t.append(ts)
                if typ == "MISSION_COUNT":
                    mission.transfers.append((ts, {}))  # a new transfer, upload or download
                continue
            if (
                sysid is None
                and typ == "HEARTBEAT"
                and comp == VEHICLE_COMPID
                and msg.type != mavlink.MAV_TYPE_GCS
                and src != SIM_SYSID
            ):
                sysid = src
            if sysid is None or src != sysid or comp != VEHICLE_COMPID:
                continue
            if typ == "LOCAL_POSITION_NED":
                r = rows["est"]
                r["t"].append(ts), r["alt"].append(-msg.z), r["climb"].append(-msg.vz)
            elif typ == "POSITION_TARGET_LOCAL_NED":
                r = rows["ref"]
                r["t"].append(ts), r["alt"].append(-msg.z), r["climb"].append(-msg.vz), r["accel"].append(-msg.afz)
            elif typ == "ALTITUDE":
                rows["baro"]["t"].append(ts)
                rows["baro"]["alt"].append(msg.altitude_monotonic)
                epochs.append(ts - msg.time_usec / 1e6)
            elif typ == "HIL_ACTUATOR_CONTROLS":
                rows["u"]["t"].append(ts)
                rows["u"]["u"].append(msg.controls[0])
            elif typ == "PID_TUNING":
                r = rows["pid"]
                for k, v in (
                    ("t", ts),
                    ("accel_cmd", msg.desired),
                    ("err_alt", msg.achieved),
                    ("ff", msg.FF),
                    ("p", msg.P),
                    ("i", msg.I),
                    ("d", msg.D),
                ):
                    r[k].append(v)
            elif typ == "ESTIMATOR_STATUS":
                r = rows["estst"]
                for k, v in (
                    ("t", ts),
                    ("ratio", msg.pos_vert_ratio),
                    ("innov", msg.vel_ratio),
                    ("std", msg.pos_vert_accuracy),
                    ("valid", float(bool(msg.flags & mavlink.ESTIMATOR_POS_VERT_ABS))),
                ):
                    r[k].append(v)
            elif typ == "EXTENDED_SYS_STATE":
                rows["landed"]["t"].append(ts)
                rows["landed"]["state"].append(msg.landed_state)
            elif typ == "HEARTBEAT":
                rows["hb"]["t"].append(ts)
                rows["hb"]["armed"].append(float(bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)))
                rows["hb"]["mode"].append(msg.custom_mode)
            elif typ == "STATUSTEXT":
                texts.append((ts, msg.text))
            elif typ == "COMMAND_ACK":
                for cmd in reversed(commands):
                    if cmd.command == msg.command and cmd.result is None:
                        cmd.result, cmd.ack_t = msg.result, ts
                        break
            elif typ == "PARAM_VALUE":
                params[msg.param_id] = msg.param_value
            elif typ == "MISSION_ITEM_REACHED":
                if not mission.reached or mission.reached[-1] != (ts, msg.seq):  # logged once per stream
                    mission.reached.append((ts, msg.seq))
            elif typ == "MISSION_CURRENT":
                row = (ts, msg.seq, msg.total, getattr(msg, "mission_state", 0))
                if not mission.current or mission.current[-1][1:] != row[1:]:
                    mission.current.append(row)
    finally:
        conn.close()
    if n == 0 or sysid is None:
        raise LogError(f"{path}: no vehicle messages (not a vtol-sitl .tlog?)")
    epoch = float(np.median(epochs)) if epochs else (rows["est"]["t"][0] if rows["est"]["t"] else 0.0)
    if not rows["truth"]["t"] and truth_vehicle["t"]:
        rows["truth"] = truth_vehicle
    for r in rows.values():
        r["t"] = [x - epoch for x in r["t"]]
    series = {name: _finish(r) for name, r in rows.items()}
    tr = series["truth"]
    # SIM_STATE carries altitude above sea level; the ground is the lowest the vehicle ever was (z >= 0).
    ground = float(np.min(tr["alt_amsl"])) if len(tr["t"]) else 0.0
    tr["alt"] = tr["alt_amsl"] - ground
    for cmd in commands:
        cmd.t -= epoch
        cmd.ack_t -= epoch
    mission._shift(epoch)
    return FlightLog(path, sysid, series, [(t - epoch, s) for t, s in texts], commands, params, mission)
