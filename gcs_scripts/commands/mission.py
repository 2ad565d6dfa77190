"""``vtol-gcs mission upload FILE | download [FILE] | clear | start | status``: the vehicle's mission.

Files are QGroundControl's ``.plan`` or the ``QGC WPL 110`` text of MAVProxy's ``wp save`` (``.waypoints``),
seq 0 the home position (:mod:`gcs_scripts.mission_files`); the transfers follow the MAVLink mission protocol
(:mod:`gcs_scripts.mission_protocol`). ``start`` flies the uploaded mission as QGroundControl's Start Mission does
(GUIDED, arm, MAV_CMD_MISSION_START) and waits on vehicle time until it ends, with a progress line: item i/n, the
altitude and its target, and the estimated time left (:mod:`gcs_scripts.mission_flight`).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .. import cli_support, mission_flight
from ..cli_support import Context, GcsError, Result
from ..mission_files import MissionFileError, MissionItem, command_name, frame_name, read_mission, write_mission
from ..mission_protocol import MISSION_STATE_NAMES, MissionError

NAME = "mission"
HELP = "upload, download, clear, start or show the vehicle's mission (.plan or QGC WPL 110 files)"
ACTIONS = ("upload", "download", "clear", "start", "status")


def add_arguments(ap) -> None:
    sub = ap.add_subparsers(dest="action", required=True, metavar="ACTION")
    up = sub.add_parser("upload", help="send a .plan or .waypoints file to the vehicle")
    up.add_argument("file", type=Path, metavar="FILE")
    down = sub.add_parser("download", help="read the vehicle's mission; write FILE (.plan or .waypoints) or print it")
    down.add_argument("file", type=Path, metavar="FILE", nargs="?")
    sub.add_parser("clear", help="delete the vehicle's mission")
    sub.add_parser("start", help="arm if needed, start the mission and wait until it has been flown")
    sub.add_parser("status", help="the current item, the mission's state and length")
    for p in sub.choices.values():
        cli_support.add_vehicle_options(p, timeout_s=600.0 if p.prog.endswith("start") else 30.0)
        cli_support.add_json_option(p)


def _items_table(items: list[MissionItem]) -> str:
    head = f"{'seq':>3}  {'command':<27} {'frame':<18} {'param1':>8} {'param2':>8} {'alt':>8}"
    lines = [head, "-" * len(head)]
    for it in items:
        lines.append(
            f"{it.seq:>3}  {command_name(it.command):<27} {frame_name(it.frame):<18} "
            f"{cli_support.fmt(it.param1, '.2f'):>8} {cli_support.fmt(it.param2, '.2f'):>8} {it.z:>8.2f}"
        )
    return "\n".join(lines)


def _item_json(it: MissionItem) -> dict:
    return {
        "seq": it.seq,
        "command": it.command,
        "command_name": command_name(it.command),
        "frame": it.frame,
        "params": list(it.params),
        "x": it.x,
        "y": it.y,
        "z": it.z,
        "autocontinue": it.autocontinue,
    }


def upload(ctx: Context) -> Result:
    try:
        mission = read_mission(ctx.args.file)
    except MissionFileError as exc:
        raise GcsError(str(exc), cli_support.EXIT_USAGE) from None
    for w in mission.warnings:
        ctx.err.write(f"vtol-gcs mission: warning: {w}\n")
    client = ctx.vehicle()
    client.mission_upload(mission.items)
    n = len(mission.items) - 1
    data = {"file": str(ctx.args.file), "items": n, "warnings": mission.warnings}
    return Result(data, f"uploaded {n} items (and home) from {ctx.args.file}")


def download(ctx: Context) -> Result:
    items = ctx.vehicle().mission_download()
    data: dict = {"items": [_item_json(it) for it in items]}
    if ctx.args.file is not None:
        if not items:
            raise GcsError("the vehicle has no mission (not even home): nothing written")
        try:
            write_mission(ctx.args.file, items)
        except MissionFileError as exc:
            raise GcsError(str(exc)) from None
        data["file"] = str(ctx.args.file)
        return Result(data, f"downloaded {max(len(items) - 1, 0)} items (and home) to {ctx.args.file}")
    if not items:
        return Result(data, "the vehicle has no mission")
    return Result(data, _items_table(items))


def clear(ctx: Context) -> Result:
    ctx.vehicle().mission_clear()
    return Result({"cleared": True}, "mission cleared")


def status(ctx: Context) -> Result:
    client = ctx.vehicle()
    msg = client.expect("MISSION_CURRENT", since=client.counts.get("MISSION_CURRENT", 0), wall_s=3.0)
    count = client.mission_count().count
    s = client.state
    data = {
        "count": max(count - 1, 0),
        "mode": s.mode,
        "armed": s.armed,
        "landed": s.landed,
        "alt_m": s.alt_m,
        "time_s": s.time_s,
    }
    if msg is None:
        data.update(seq=None, total=None, mission_state=None)
        text = f"mission: {data['count']} items; no MISSION_CURRENT from the vehicle"
    else:
        state = MISSION_STATE_NAMES.get(getattr(msg, "mission_state", 0), "?")
        data.update(seq=msg.seq, total=msg.total, mission_state=state)
        text = f"mission: item {msg.seq}/{msg.total}, {state}"
    alt = cli_support.fmt(s.alt_m, ".2f", "m")
    text += f"; {s.mode}, {'armed' if s.armed else 'disarmed'}, {s.landed}, altitude {alt}"
    return Result(data, text)


def start(ctx: Context) -> Result:
    client = ctx.vehicle()
    items = client.mission_download()
    data = mission_flight.start_and_fly(client, items, on_progress=ctx.progress.show)
    ctx.progress.done()
    reached = " ".join(str(r["seq"]) for r in data["reached"])
    text = (
        f"mission flown: {data['items']} items in {data['duration_s']:.1f} s of vehicle time "
        f"(estimated {data['estimated_s']:.0f} s); items reached: {reached or 'none reported'}; "
        f"now {data['mode']}, {data['landed']}, {'armed' if data['armed'] else 'disarmed'}"
    )
    return Result(data, text)


def run(ctx: Context) -> Result:
    try:
        return {"upload": upload, "download": download, "clear": clear, "start": start, "status": status}[
            ctx.args.action
        ](ctx)
    except MissionError as exc:
        raise GcsError(str(exc), result=exc.result_name, seq=exc.seq) from None


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
