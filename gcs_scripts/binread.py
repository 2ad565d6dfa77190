"""Read a vtol-sitl onboard log (DataFlash ``.bin``) into the same :class:`~.logread.FlightLog` as a ``.tlog``, so
``vtol-gcs plot`` and ``analyze`` take either. Time is the rows' TimeUS (vehicle time), the tlog reader's clock.

The series from the vehicle's messages (ArduPilot's names and fields): ``est`` CTUN.Alt and CRt, ``ref`` CTUN.DAlt
and DCRt, ``baro`` CTUN.BAlt, ``u`` CTUN.ThO × the largest command (from the logged VEH_* and THR_MAX_G), ``pid``
PIDA, ``estst`` XKV1, ``truth`` SIMV (above the field), ``landed`` and ``hb`` from EV and MODE; ``texts`` from
MSG, ``params`` from PARM. A .bin has no commands and no mission.
"""

from __future__ import annotations

import math
from pathlib import Path

from pymavlink.DFReader import DFReader_binary

from .logread import DEFAULT_PARAMS, G_MPS2, FlightLog, LogError, _finish, empty_rows

EV_ARMED, EV_DISARMED, EV_LAND_COMPLETE, EV_NOT_LANDED = 10, 11, 18, 28  # ArduPilot's LogEvent
ON_GROUND, TAKEOFF = 1, 3  # MAV_LANDED_STATE: leaving the ground is the takeoff


def _rows() -> dict[str, dict[str, list]]:
    rows = empty_rows()
    rows["truth"] = {"t": [], "alt": [], "climb": []}  # SIMV: above the field already
    return rows


def _add(rows: dict, series: str, **values: float) -> None:
    for key, value in values.items():
        rows[series][key].append(value)


def _state(rows: dict, series: str, t: float, **values: float) -> None:
    """A state row at ``t``; several at one instant (MODE and EV of one tick): the last one holds."""
    r = rows[series]
    if r["t"] and r["t"][-1] == t:
        for key, value in values.items():
            r[key][-1] = value
        return
    _add(rows, series, t=t, **values)


def read_bin(path: str | Path) -> FlightLog:
    path = Path(path)
    if not path.is_file():
        raise LogError(f"{path}: no such file")
    try:
        reader = DFReader_binary(str(path))
    except Exception as exc:  # pymavlink raises plain exceptions on a file that is not DataFlash
        raise LogError(f"{path}: not a DataFlash log ({type(exc).__name__})") from None
    rows, texts, params = _rows(), [], {}
    ctun: list = []
    armed, mode = 0.0, math.nan
    while (m := reader.recv_msg()) is not None:
        kind = m.get_type()
        if kind == "PARM":
            params[m.Name] = float(m.Value)
            continue
        t = m.TimeUS / 1e6 if hasattr(m, "TimeUS") else math.nan
        if kind == "CTUN":
            ctun.append((t, m))
        elif kind == "PIDA":
            _add(rows, "pid", t=t, accel_cmd=m.P + m.I + m.D + m.FF, err_alt=m.Err, ff=m.FF, p=m.P, i=m.I, d=m.D)
        elif kind == "XKV1":
            _add(rows, "estst", t=t, ratio=m.TR, innov=m.Innov, std=m.SDAlt, valid=1.0)
        elif kind == "SIMV":
            _add(rows, "truth", t=t, alt=m.Alt, climb=m.CRt)
        elif kind == "MSG":
            texts.append((t, m.Message))
        elif kind in ("EV", "MODE"):
            if kind == "MODE":
                mode = float(m.Mode)
            elif m.Id in (EV_ARMED, EV_DISARMED):
                armed = 1.0 if m.Id == EV_ARMED else 0.0
            elif m.Id in (EV_NOT_LANDED, EV_LAND_COMPLETE):
                _state(rows, "landed", t, state=TAKEOFF if m.Id == EV_NOT_LANDED else ON_GROUND)
            _state(rows, "hb", t, armed=armed, mode=mode)
    if not ctun:
        raise LogError(f"{path}: no CTUN rows (not a vtol-sitl .bin?)")
    u_max = _u_max(params)
    for t, m in ctun:
        _add(rows, "est", t=t, alt=m.Alt, climb=m.CRt / 100.0)
        _add(rows, "ref", t=t, alt=m.DAlt, climb=m.DCRt / 100.0, accel=0.0)
        _add(rows, "baro", t=t, alt=m.BAlt)
        _add(rows, "u", t=t, u=m.ThO * u_max)
    series = {name: _finish(r) for name, r in rows.items()}
    return FlightLog(path, None, series, texts=texts, params=params)


def _u_max(params: dict[str, float]) -> float:
    """The largest motor command, sqrt(THR_MAX_G · m · g / k_u), as the autopilot's model has it."""

    def p(name: str) -> float:
        return params.get(name, DEFAULT_PARAMS[name])

    return math.sqrt(p("THR_MAX_G") * p("VEH_MASS") * G_MPS2 / p("VEH_KU"))
