"""``python -m sim_bridge.tools.same_flight``: does a change keep the vehicle's behaviour? Fly one seeded, scripted
lockstep flight with the code of a checkout, then compare two such flights message by message.

``fly TREE OUT`` runs ``vtol-sim`` and ``vtol-autopilot`` from the checkout ``TREE`` (its code on PYTHONPATH) with
seed, script and duration fixed (``--param NAME=VALUE`` is passed on to the autopilot), one GCS endpoint drained by
a local socket, and writes ``OUT/flight.tlog`` and the sim's float64 ``OUT/truth.csv``. ``compare A B`` reads both
tlogs and reports the first message whose id, source component or fields differ, and whether the truth CSVs are
bit-identical; exit 0 when both hold.

What runs on the wall clock cannot repeat and is left out of the comparison: HEARTBEAT (it also goes out once a
second of wall time), SYSTEM_TIME's ``time_unix_usec`` (the host's calendar), and SYS_STATUS's ``load`` and
``errors_count3`` (the loop's own measured work time and task overruns). Sequence numbers are not compared:
a wall-clock heartbeat shifts them.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
from collections import Counter
from pathlib import Path

SCRIPT = "arm@2,takeoff:10@3,alt:6@20,land@30"
WALL_MESSAGES = {"HEARTBEAT"}
WALL_FIELDS = {"SYSTEM_TIME": {"time_unix_usec"}, "SYS_STATUS": {"load", "errors_count3"}}
STOP_WAIT_S = 10.0


def fly(tree: Path, out: Path, instance: int, seed: int, duration_s: float, params: tuple[str, ...] = ()) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*.tlog"):
        old.unlink()
    env = dict(os.environ, PYTHONPATH=str(tree))
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(0.2)
    done = threading.Event()

    def drain() -> None:
        while not done.is_set():
            try:
                sink.recv(65535)
            except OSError:
                pass

    threading.Thread(target=drain, daemon=True).start()
    py, common = sys.executable, ["--instance", str(instance)]
    # A fresh state folder: a value the vehicle saved on an earlier flight into OUT (the learnt MOT_THST_HOVER)
    # would start this one differently.
    shutil.rmtree(out / "state", ignore_errors=True)
    with open(out / "sim.log", "w") as sim_log, open(out / "autopilot.log", "w") as ap_log:
        sim = subprocess.Popen(
            [py, "-m", "sim_bridge.sim", *common, "--seed", str(seed), "--duration", str(duration_s)]
            + ["--truth-csv", str(out / "truth.csv")],
            cwd=tree, env=env, stdout=sim_log, stderr=subprocess.STDOUT,
        )  # fmt: skip
        ap = subprocess.Popen(
            [py, "-m", "autopilot", *common, "--no-default-gcs", "--gcs", f"udpout:127.0.0.1:{sink.getsockname()[1]}"]
            + ["--log-dir", str(out), "--state-dir", str(out / "state"), "--script", SCRIPT]
            + [a for p in params for a in ("--param", p)],
            cwd=tree, env=env, stdout=ap_log, stderr=subprocess.STDOUT,
        )  # fmt: skip
        try:
            sim.wait(timeout=600)  # the sim ends the flight at --duration of sim time
        finally:
            ap.send_signal(signal.SIGTERM)  # the autopilot has answered the last frame: stop it and close its log
            ap.wait(STOP_WAIT_S)
            done.set()
    (tlog,) = out.glob("vtol-*.tlog")
    return tlog.rename(out / "flight.tlog")


def messages(path: Path) -> list[tuple[str, int, int, tuple]]:
    """(type, id, source component, fields) of every message in a tlog, wall-clock fields left out."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while (m := log.recv_msg()) is not None:
        name = m.get_type()
        skip = WALL_FIELDS.get(name, set())
        fields = tuple((f, repr(getattr(m, f))) for f in m.get_fieldnames() if f not in skip)
        out.append((name, m.get_msgId(), m.get_srcComponent(), fields))
    return out


def compare(a: Path, b: Path) -> bool:
    ma, mb = messages(a / "flight.tlog"), messages(b / "flight.tlog")
    ka = [m for m in ma if m[0] not in WALL_MESSAGES]
    kb = [m for m in mb if m[0] not in WALL_MESSAGES]
    left_out = Counter(m[0] for m in ma if m[0] in WALL_MESSAGES), Counter(m[0] for m in mb if m[0] in WALL_MESSAGES)
    print(f"{a}: {len(ma)} messages, {len(ka)} compared; {b}: {len(mb)} messages, {len(kb)} compared")
    print(f"left out (wall clock): {dict(left_out[0])} and {dict(left_out[1])}")
    first = next((i for i, (x, y) in enumerate(zip(ka, kb, strict=False)) if x != y), None)
    same = first is None and len(ka) == len(kb)
    if same:
        print("messages: the same sequence of (id, component, fields)")
    elif first is None:
        print(f"messages: one log is longer ({len(ka)} vs {len(kb)})")
    else:
        print(f"messages: the first difference is message {first}: {ka[first][0]} vs {kb[first][0]}")
        for (fa, va), (_fb, vb) in zip(ka[first][3], kb[first][3], strict=False):
            if va != vb:
                print(f"  {fa}: {va} vs {vb}")
    ta, tb = (a / "truth.csv").read_bytes(), (b / "truth.csv").read_bytes()
    print(f"truth.csv: {'bit-identical' if ta == tb else 'DIFFERENT'} ({len(ta)} and {len(tb)} bytes)")
    return same and ta == tb


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim_bridge.tools.same_flight", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fly", help="fly the seeded flight with the code of TREE, into OUT")
    f.add_argument("tree", type=Path)
    f.add_argument("out", type=Path)
    f.add_argument("--instance", type=int, default=47, help="instance number (ports 4560+10*i ...; default 47)")
    f.add_argument("--seed", type=int, default=5)
    f.add_argument("--duration", type=float, default=45.0, help="sim seconds (default 45)")
    f.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a parameter at start (repeatable): a new feature off, to compare with old code",
    )
    c = sub.add_parser("compare", help="compare the flights in two OUT folders")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = ap.parse_args(argv)
    if args.cmd == "fly":
        print(fly(args.tree.resolve(), args.out.resolve(), args.instance, args.seed, args.duration, tuple(args.param)))
        return 0
    return 0 if compare(args.a, args.b) else 1


if __name__ == "__main__":
    sys.exit(main())
