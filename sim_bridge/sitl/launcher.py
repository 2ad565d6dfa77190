"""``vtol-sitl``: start a sim and an autopilot per instance, like ArduPilot's ``sim_vehicle.py``.

Instance i's ports are the plan in :mod:`autopilot.wire.instance`; its sysid is i+1. ``-n N`` takes the N usable
instance numbers from ``--first-instance`` on (:func:`autopilot.wire.instance.plan`). Each process writes
to its own log file, and starts as a fork of this process's fork server (:mod:`.zygote`: the imports done once),
or as a new interpreter where a fork would not be the same. In lockstep each sim/autopilot pair is pinned to one
core: waking a sleeping process on the other core (on a VM) costs about as much as a step's work. The exception is
a single instance at ``--speed 0`` on a machine with two or more cores: there the sim and the autopilot each get a
core of their own and busy-wait for each other's datagrams (``--spin-us``), which keeps their caches warm and lets the
autopilot's telemetry and logging run while the sim steps; the pair then uses two cores fully while it runs
(``--no-spin`` turns it off). Ctrl-C or SIGTERM stops everything (terminate, wait, kill); a child that dies
ends the run with a non-zero exit and the tail of its log.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from autopilot.core.errors import ConfigError
from autopilot.wire.instance import MAX_INSTANCE, instance_ok, plan, ports, sysid_for
from autopilot.wire.lifetime import parent_env

from . import zygote
from .instances import claim_instance, core_for, ports_free
from .zygote import ZygoteProcess

STOP_WAIT_S = 3.0
SPIN_US = 500  # busy-wait budget of a spinning pair (a few steps' work; a miss falls back to sleeping)


@dataclass
class Instance:
    """One sim + autopilot pair and its log files."""

    index: int
    log_dir: Path
    state_dir: Path
    speed: float = 0.0
    realtime: bool = False
    seed: int = 1
    rate_hz: float = 100.0
    pin: bool = True
    spin_us: int = 0  # lockstep: busy-wait budget; > 0 puts the sim and the autopilot on two different cores
    sim_args: list[str] = field(default_factory=list)
    autopilot_args: list[str] = field(default_factory=list)
    procs: dict[str, subprocess.Popen | ZygoteProcess] = field(default_factory=dict)
    logs: dict[str, Path] = field(default_factory=dict)

    @property
    def sysid(self) -> int:
        return sysid_for(self.index)

    @property
    def ports(self) -> dict[str, int]:
        return ports(self.index)

    def endpoints(self) -> dict[str, str]:
        p = self.ports
        return {
            "mavproxy": f"udpin:127.0.0.1:{p['qgc']}",
            "qgroundcontrol": f"UDP 127.0.0.1:{p['qgc']} (autopilot sends there)",
            "mavsdk": f"udpin://0.0.0.0:{p['mavsdk']}",  # MAVSDK 2+ spelling (docs/clients.md)
            "tcp": f"tcp:127.0.0.1:{p['tcp']}",
            "sim": f"udp 127.0.0.1:{p['sim']}",
        }

    def _cmd(self, what: str) -> list[str]:
        py = sys.executable
        if what == "sim":
            cmd = [
                py,
                "-m",
                "sim_bridge.sim",
                "--instance",
                str(self.index),
                "--seed",
                str(self.seed),
                "--rate-hz",
                f"{self.rate_hz:g}",
                "--speed",
                f"{self.speed:g}",
            ]
            if self.realtime:
                cmd.append("--realtime")
            elif self.spinning:
                cmd += ["--spin-us", str(self.spin_us)]
            return cmd + self.sim_args
        cmd = [
            py,
            "-m",
            "autopilot",
            "--instance",
            str(self.index),
            "--rate-hz",
            f"{self.rate_hz:g}",
            "--log-dir",
            str(self.log_dir),
            "--state-dir",
            str(self.state_dir),
        ]
        if self.realtime:
            cmd.append("--realtime")
        elif self.spinning:
            cmd += ["--spin-us", str(self.spin_us)]
        return cmd + self.autopilot_args

    @property
    def spinning(self) -> bool:
        """Busy-waiting needs a core per process: never on one CPU, never in realtime."""
        return self.spin_us > 0 and self.pin and not self.realtime and len(os.sched_getaffinity(0)) > 1

    def cores(self) -> dict[str, int]:
        """The core each process is pinned to in lockstep: :func:`core_for` for both, or for the autopilot the
        next core when the pair spins."""
        cpus = sorted(os.sched_getaffinity(0))
        sim = core_for(self.index, cpus)
        return {"sim": sim, "autopilot": cpus[(cpus.index(sim) + 1) % len(cpus)] if self.spinning else sim}

    def start(self, which: tuple[str, ...] = ("sim", "autopilot")) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.state_dir.mkdir(parents=True, exist_ok=True)
        cpus = sorted(os.sched_getaffinity(0))
        cores = self.cores()
        for what in which:
            log = self.log_dir / f"{what}-{self.index}.log"
            self.logs[what] = log
            self.procs[what] = self._spawn(self._cmd(what), log)
            if self.pin and not self.realtime and len(cpus) > 1:
                try:
                    os.sched_setaffinity(self.procs[what].pid, {cores[what]})
                except OSError:
                    pass

    @staticmethod
    def _spawn(cmd: list[str], log: Path) -> subprocess.Popen | ZygoteProcess:
        """``cmd`` (``python -m module …``) as a fork of this process's fork server (:mod:`.zygote`), or as a new
        interpreter where a fork would not be the same; its output appended to ``log``."""
        env = parent_env()  # each child ends with this process (see autopilot.wire.lifetime)
        with open(log, "ab") as fh:  # (the log exists when this returns, as a reader of it expects)
            proc = zygote.start(cmd[2], cmd[3:], env, str(log)) if cmd[1] == "-m" else None
            if proc is not None:
                return proc
            return subprocess.Popen(
                cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True, env=env
            )

    def dead(self) -> list[str]:
        return [w for w, p in self.procs.items() if p.poll() is not None]

    def stop_one(self, what: str, kill: bool = False) -> None:
        proc = self.procs.pop(what, None)
        if proc is None:
            return
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL if kill else signal.SIGTERM)
            try:
                proc.wait(STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(STOP_WAIT_S)

    def stop(self) -> None:
        # Autopilot first so its tlog closes cleanly while the sim still answers.
        for what in ("autopilot", "sim"):
            self.stop_one(what)

    def tail(self, what: str, lines: int = 10) -> str:
        try:
            return "\n".join(self.logs[what].read_text(errors="replace").splitlines()[-lines:])
        except (OSError, KeyError):
            return ""


def spin_us_for(speed: float, instances: int, no_spin: bool = False) -> int:
    """Busy-wait budget for vtol-sitl's pairs: only one instance flat out (speed 0) may take two cores."""
    return SPIN_US if speed == 0 and instances == 1 and not no_spin else 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vtol-sitl", description="Start N lockstep (or realtime) vtol-sitl vehicles.")
    ap.add_argument(
        "-n",
        "--instances",
        type=int,
        default=1,
        help="number of vehicles (default 1); they take the usable instance numbers from --first-instance on, "
        "passing by 10, 20, ... (ports shared with another instance)",
    )
    ap.add_argument("--first-instance", type=int, default=0, help="instance number of the first vehicle (default 0)")
    ap.add_argument(
        "--first-free",
        action="store_true",
        help="take the first free instances from --first-instance on (ports free, not held by a test run "
        "or a benchmark), passing by the others, instead of refusing a busy one",
    )
    ap.add_argument(
        "--speed", type=float, default=1.0, help="lockstep speed, sim s per wall s; 0 = as fast as possible (default 1)"
    )
    ap.add_argument("--realtime", action="store_true", help="wall-clock mode instead of lockstep")
    ap.add_argument("--rate-hz", type=float, default=100.0, help="control rate (default 100)")
    ap.add_argument("--seed", type=int, default=1, help="seed of instance 0; instance i uses seed+i (default 1)")
    ap.add_argument("--log-dir", default="logs", help="folder for process logs and tlogs (default ./logs)")
    ap.add_argument("--state-dir", default="state", help="folder for per-instance parameters (default ./state)")
    ap.add_argument("--no-pin", action="store_true", help="do not pin each lockstep pair to one core")
    ap.add_argument(
        "--no-spin",
        action="store_true",
        help="at --speed 0 with one instance, keep the pair on one core instead of busy-waiting on two",
    )
    ap.add_argument("--sim-arg", action="append", default=[], help="extra argument for every vtol-sim (repeatable)")
    ap.add_argument(
        "--autopilot-arg", action="append", default=[], help="extra argument for every vtol-autopilot (repeatable)"
    )
    return ap


class _Refused(Exception):
    """A usage error of ``vtol-sitl``: the one line printed before exiting 2."""


def _check_options(args: argparse.Namespace) -> None:
    first = args.first_instance
    if not (0 <= first <= MAX_INSTANCE) or not (args.first_free or instance_ok(first)):
        raise _Refused(
            f"--first-instance {first}: use 0..{MAX_INSTANCE} but not 10, 20, ... (their MAVSDK port 14540+i is "
            "another instance's QGC port 14550+10*j); a swarm passes by those itself"
        )
    if args.speed < 0:
        raise _Refused(f"--speed {args.speed}: use 0 or a positive factor")


def _instance_numbers(args: argparse.Namespace, locks: list) -> list[int]:
    """The instances to start: the plan's ``-n`` usable numbers from ``--first-instance`` on (10, 20, ... left
    out), each claimed and passed by when taken with ``--first-free`` (its lock appended to ``locks``), or else
    refused when another vehicle holds its sim or TCP port."""

    def claim(i: int) -> bool:
        try:
            locks.append(claim_instance(i, i)[1])
        except RuntimeError:
            return False
        return True

    try:
        numbers = plan(args.instances, args.first_instance, claim if args.first_free else lambda i: True)
    except ConfigError as exc:
        raise _Refused(str(exc)) from None
    for i in numbers:
        if not args.first_free and not ports_free(i, gcs=False):
            p = ports(i)
            raise _Refused(
                f"instance {i}: its sim port {p['sim']} or TCP port {p['tcp']} is in use (another "
                "vehicle?); --first-free takes the next free instance"
            )
    return numbers


def _passed_by(numbers: list[int]) -> str:
    """The line saying which numbers between the first and the last vehicle's a swarm left out, and why."""
    gaps = sorted(set(range(numbers[0], numbers[-1] + 1)) - set(numbers))
    if not gaps:
        return ""
    why = ", ".join(f"{i} ({'ports shared with another instance' if not instance_ok(i) else 'taken'})" for i in gaps)
    return f"vtol-sitl: {len(numbers)} vehicles on instances {numbers[0]}..{numbers[-1]}, passing by {why}"


def _start_instance(args: argparse.Namespace, i: int) -> Instance:
    """Start instance ``i`` and print where to connect to it."""
    inst = Instance(
        i,
        Path(args.log_dir) / f"instance-{i}",
        Path(args.state_dir) / f"instance-{i}",
        speed=args.speed,
        realtime=args.realtime,
        seed=args.seed + i,
        rate_hz=args.rate_hz,
        pin=not args.no_pin,
        sim_args=args.sim_arg,
        autopilot_args=args.autopilot_arg,
        spin_us=spin_us_for(args.speed, args.instances, args.no_spin),
    )
    inst.start()
    ep = inst.endpoints()
    print(
        f"instance {i}: sysid {inst.sysid}; MAVProxy --master={ep['mavproxy']}; "
        f"QGroundControl {ep['qgroundcontrol']}; "
        f"MAVSDK {ep['mavsdk']}; TCP {ep['tcp']}; logs {inst.log_dir}",
        flush=True,
    )
    if inst.spinning:
        cores = inst.cores()
        print(
            f"instance {i}: as fast as possible with the sim on core {cores['sim']} and the autopilot on core "
            f"{cores['autopilot']}, busy-waiting for each other (both cores stay busy; --no-spin shares one core)",
            flush=True,
        )
    return inst


def _supervise(instances: list[Instance], stop: dict) -> int:
    """Until a signal sets ``stop["flag"]`` (0) or a process of an instance dies (1, its log's tail printed)."""
    rc = 0
    while not stop["flag"]:
        for inst in instances:
            for what in inst.dead():
                code = inst.procs[what].returncode
                print(
                    f"vtol-sitl: {what} of instance {inst.index} exited with code {code}; log {inst.logs[what]}:\n"
                    f"{inst.tail(what)}",
                    file=sys.stderr,
                )
                rc = 1
        if rc:
            break
        time.sleep(0.5)  # supervisor poll of the children, not a synchronisation
    return rc


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    locks: list = []  # the locks of --first-free claims, held while the vehicles run
    try:
        _check_options(args)
        numbers = _instance_numbers(args, locks)
    except _Refused as exc:
        print(f"vtol-sitl: {exc}", file=sys.stderr)
        return 2
    stop = {"flag": False}

    def on_signal(*_a):
        stop["flag"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    instances: list[Instance] = []
    try:
        for i in numbers:
            instances.append(_start_instance(args, i))
        if _passed_by(numbers):  # after the vehicles' own lines, which scripts read first
            print(_passed_by(numbers), flush=True)
        rc = _supervise(instances, stop)
    finally:
        for inst in instances:
            inst.stop()
    print("vtol-sitl: stopped", flush=True)
    return rc


if __name__ == "__main__":
    sys.exit(main())
