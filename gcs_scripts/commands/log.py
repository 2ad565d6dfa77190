"""``vtol-gcs log list|download|erase``: the vehicle's onboard logs (DataFlash ``.bin``) over the MAVLink log protocol.

The client side of LOG_REQUEST_LIST / LOG_ENTRY and LOG_REQUEST_DATA / LOG_DATA as QGroundControl's Log Download
plays it: the list asked for again until it comes; the log asked for in bins of 512 LOG_DATA (90 bytes each), and
after each bin the first chunk still missing and the rest of its bin asked for again, until every chunk came.
``erase`` sends LOG_ERASE (the vehicle refuses it while armed) and lists again to see the result.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from .. import cli_support
from ..cli_support import Context, GcsError, Result, UsageError
from ..client import VehicleClient

NAME = "log"
HELP = "list, download or erase the vehicle's onboard logs (.bin) over the MAVLink log protocol"
DATA_BYTES = 90  # LOG_DATA.data
BIN_CHUNKS = 512  # LOG_DATA per request, as QGroundControl asks
QUIET_S = 0.3  # wall: a request's LOG_DATA are over when none came for this long
LIST_RETRY_S = 0.5


def add_arguments(ap) -> None:
    sub = ap.add_subparsers(dest="action", required=True, metavar="ACTION")
    p = sub.add_parser("list", help="list the logs: id, size, date", description="list the logs: id, size, date")
    p = sub.add_parser("download", help="download log ID to a file", description="download log ID to a file")
    p.add_argument("id", type=int, metavar="ID", help="the log's id in the list (1 = the oldest)")
    p.add_argument("-o", "--output", type=Path, default=None, help="file to write (default log-ID.bin)")
    p = sub.add_parser("erase", help="erase every log (refused while armed)", description="erase every log")
    for p in sub.choices.values():
        cli_support.add_vehicle_options(p, timeout_s=60.0)
        cli_support.add_json_option(p)


def list_logs(c: VehicleClient, wall_s: float) -> list:
    """The LOG_ENTRY messages of the vehicle's list (one with id 0 and num_logs 0 when it has no logs)."""
    c.conn.mav.log_request_list_send(c.sysid, 1, 0, 0xFFFF)
    entries: dict[int, object] = {}
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        m = c.recv(("LOG_ENTRY",), timeout_s=min(LIST_RETRY_S, max(end - time.monotonic(), 0.01)))
        if m is None:
            if entries:
                break
            c.conn.mav.log_request_list_send(c.sysid, 1, 0, 0xFFFF)  # the request or every answer was lost
            continue
        entries[m.id] = m
        if m.num_logs == 0 or len(entries) == m.num_logs:
            break
    return [entries[k] for k in sorted(entries)]


def download_log(c: VehicleClient, log_id: int, size: int, wall_s: float) -> tuple[bytes, int]:
    """Log ``log_id`` of ``size`` bytes, as QGroundControl downloads it; (its bytes, the requests sent). Missing
    chunks at the deadline leave the bytes short."""
    chunks = -(-size // DATA_BYTES)
    got: dict[int, bytes] = {}
    requests, end = 0, time.monotonic() + wall_s
    while len(got) < chunks and time.monotonic() < end:
        first = next(k for k in range(chunks) if k not in got)
        last = min((first // BIN_CHUNKS + 1) * BIN_CHUNKS, chunks)
        c.conn.mav.log_request_data_send(c.sysid, 1, log_id, first * DATA_BYTES, (last - first) * DATA_BYTES)
        requests += 1
        while (m := c.recv(("LOG_DATA",), timeout_s=QUIET_S)) is not None:
            if m.id == log_id and m.count:
                got[m.ofs // DATA_BYTES] = bytes(m.data[: m.count])
    c.conn.mav.log_request_end_send(c.sysid, 1)
    return b"".join(got.get(k, b"") for k in range(chunks)), requests


def _describe(entries: list) -> list[dict]:
    return [{"id": e.id, "size": e.size, "time_utc": e.time_utc} for e in entries if e.id]


def _table(logs: list[dict]) -> str:
    if not logs:
        return "no logs"
    lines = [f"{'id':>4}  {'size':>10}  date (UTC)"]
    for log in logs:
        when = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(log["time_utc"])) if log["time_utc"] else "-"
        lines.append(f"{log['id']:>4}  {log['size']:>10}  {when}")
    return "\n".join(lines)


def run(ctx: Context) -> Result:
    c = ctx.vehicle()
    a = ctx.args
    action = a.action
    if action not in ("list", "download", "erase"):
        raise UsageError(f"unknown action {action!r}")
    if action == "erase":
        c.conn.mav.log_erase_send(c.sysid, 1)
    logs = _describe(list_logs(c, ctx.deadline.left()))
    if action == "list":
        return Result({"action": "list", "logs": logs}, _table(logs))
    if action == "erase":
        ok = not logs
        text = "logs erased" if ok else f"{len(logs)} logs left (the vehicle refuses to erase while armed)"
        return Result({"action": "erase", "logs": logs}, text, ok=ok, error="" if ok else text)
    entry = next((log for log in logs if log["id"] == a.id), None)
    if entry is None:
        raise GcsError(f"no log {a.id}: the vehicle lists {[log['id'] for log in logs] or 'none'}")
    t0 = time.monotonic()
    data, requests = download_log(c, a.id, entry["size"], ctx.deadline.left())
    wall_s = time.monotonic() - t0
    if len(data) != entry["size"]:
        raise GcsError(f"log {a.id}: {len(data)} of {entry['size']} bytes came before the timeout")
    out = a.output or Path(f"log-{a.id}.bin")
    out.write_bytes(data)
    rate = len(data) / wall_s / 1000.0 if wall_s > 0 else 0.0
    data_out = {"action": "download", "id": a.id, "file": str(out), "bytes": len(data), "wall_s": wall_s}
    return Result(data_out | {"requests": requests}, f"log {a.id}: {len(data)} bytes to {out} ({rate:.1f} kB/s)")


def main(argv: list[str] | None = None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
