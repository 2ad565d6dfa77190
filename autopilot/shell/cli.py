"""``vtol-autopilot``: command line of the autopilot process."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

# 2x2 matrices: BLAS threads only cost (an idle thread per core, and cross-core TLB shootdowns). Set before
# anything imports numpy.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from autopilot.core.errors import ConfigError  # noqa: E402
from autopilot.core.mode_table import ARDUCOPTER_MODES  # noqa: E402
from autopilot.wire.instance import MAX_INSTANCE, check_rate, ports, sysid_for  # noqa: E402

from .clock_hold import DEFAULT_TIMEOUT_S  # noqa: E402
from .identity import DEFAULT_IDENTITY, parse_identity  # noqa: E402
from .links import Endpoint, parse_endpoint  # noqa: E402


def default_endpoints(instance: int) -> list[Endpoint]:
    p = ports(instance)  # MAVSDK's port follows PX4 (14540+i): 14540+10·i would be instance i−1's QGC port
    return [
        Endpoint("udpout", "127.0.0.1", p["qgc"]),
        Endpoint("udpout", "127.0.0.1", p["mavsdk"]),
        Endpoint("tcpin", "127.0.0.1", p["tcp"]),
    ]


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="vtol-autopilot", description="vtol-sitl autopilot process (Kalman filter + PID altitude control)."
    )
    ap.add_argument(
        "-I", "--instance", type=int, default=0, help="instance number i: ports +10*i, sysid i+1 (default 0)"
    )
    ap.add_argument("--sysid", type=int, default=None, help="MAVLink system id (default instance+1)")
    ap.add_argument("--rate-hz", type=float, default=100.0, help="control rate (default 100)")
    ap.add_argument(
        "--realtime", action="store_true", help="run a fixed-rate loop on the wall clock (default: lockstep)"
    )
    ap.add_argument(
        "--spin-us",
        type=int,
        default=0,
        metavar="US",
        help="lockstep: busy-wait up to US µs for the next sensor frame before sleeping (for a sim "
        "running flat out on another core); realtime: spin up to US µs before each deadline "
        "instead of sleeping (lower lateness, more CPU); default 0",
    )
    _add_link_options(ap)
    _add_run_options(ap)
    return ap


def _add_link_options(ap: argparse.ArgumentParser) -> None:
    """Where the sim and the ground stations are."""
    ap.add_argument("--sim", default=None, help="sim address HOST:PORT (default 127.0.0.1:4560+10*i)")
    ap.add_argument(
        "--gcs",
        action="append",
        default=[],
        metavar="URL",
        help="extra GCS endpoint: udpout:HOST:PORT, udpin:HOST:PORT or tcpin:HOST:PORT (repeatable)",
    )
    ap.add_argument(
        "--gcs-sync",
        action="append",
        default=[],
        metavar="URL",
        help="lockstep: a UDP endpoint (udpout:HOST:PORT, udpin:HOST:PORT, or a PORT for udpout:127.0.0.1:PORT; a "
        "default one is taken over) whose client never loses a message: the clock waits for it, as for every TCP "
        "client; the client must answer TIMESYNC requests (repeatable)",
    )
    ap.add_argument(
        "--gcs-sync-timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        metavar="S",
        help=f"lockstep: wall seconds a client that takes nothing holds the clock before the vehicle goes on without "
        f"it (and says so); 0: no client holds the clock (default {DEFAULT_TIMEOUT_S:g})",
    )
    ap.add_argument(
        "--no-default-gcs",
        action="store_true",
        help="do not open the default endpoints (UDP 14550+10i, UDP 14540+i, TCP 5760+10i)",
    )


def _add_run_options(ap: argparse.ArgumentParser) -> None:
    """What the process keeps, runs and says it is."""
    ap.add_argument("--log-dir", default="logs", help="folder for the .tlog (default ./logs)")
    ap.add_argument("--no-tlog", action="store_true", help="do not write a .tlog")
    ap.add_argument("--state-dir", default=None, help="folder for persisted parameters (default ./state/instance-i)")
    ap.add_argument(
        "--script",
        default=None,
        metavar="PLAN",
        help="commands at fixed vehicle times, for deterministic batch runs: e.g. "
        "'arm@2,takeoff:10@3,land@20' (arm, disarm, takeoff:ALT, alt:ALT, land, mode:NAME, failure:UNIT:TYPE: "
        "MAV_CMD_INJECT_FAILURE's FAILURE_UNIT and FAILURE_TYPE numbers, with SIM_FAIL_EN 1)",
    )
    ap.add_argument(
        "--signing-key",
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing key file (64 hex chars, 32 bytes, or a passphrase); created 0600 by SETUP_SIGNING",
    )
    ap.add_argument(
        "--identity",
        default=DEFAULT_IDENTITY.value,
        metavar="NAME",
        help="who the vehicle says it is: arducopter (HEARTBEAT autopilot ARDUPILOTMEGA, so QGroundControl loads "
        "its ArduCopter plugin; the default), generic (MAV_AUTOPILOT_GENERIC) or px4 (MAV_AUTOPILOT_PX4: PX4's "
        "modes, parameter names and behaviour, so MAVSDK's examples and QGroundControl's PX4 plugin fly it)",
    )
    ap.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a parameter at start, over the saved ones, without saving it (repeatable)",
    )
    ap.add_argument("--run-for", type=float, default=None, help=argparse.SUPPRESS)


SCRIPT_MODES = {e.name: e.number for e in ARDUCOPTER_MODES.entries}  # mode:NAME in --script: ArduCopter's names


def parse_script(text: str, sysid: int) -> list:
    """``'arm@2,takeoff:10@3,land@20'`` → [(2.0, Command), ...] run through the same handler as a GCS command."""
    from autopilot.wire.dialect import MAV

    from .commands import Command

    out = []
    for item in filter(None, (x.strip() for x in text.split(","))):
        try:
            what, at = item.rsplit("@", 1)
            t = float(at)
            name, _, arg = what.partition(":")
            value = float(arg) if arg and name not in ("mode", "failure") else 0.0
            unit, kind = (float(x) for x in arg.split(":")) if name == "failure" else (0.0, 0.0)
        except ValueError:
            raise ConfigError(f"--script item {item!r}: expected NAME[:VALUE]@TIME_S") from None
        nan = float("nan")
        table = {
            "arm": (MAV.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0, 0, 0, 0, 0, 0)),
            "disarm": (MAV.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 0, 0, 0, 0, 0, 0)),
            "takeoff": (MAV.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, nan, nan, nan, value)),
            "alt": (MAV.MAV_CMD_DO_CHANGE_ALTITUDE, (value, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, 0, 0)),
            "land": (MAV.MAV_CMD_NAV_LAND, (0, 0, 0, nan, nan, nan, nan)),
            "failure": (MAV.MAV_CMD_INJECT_FAILURE, (unit, kind, 0, 0, 0, 0, 0)),  # FAILURE_UNIT:FAILURE_TYPE
        }
        if name == "mode":
            if arg.upper() not in SCRIPT_MODES:
                raise ConfigError(f"--script item {item!r}: mode must be one of {', '.join(SCRIPT_MODES)}")
            table["mode"] = (MAV.MAV_CMD_DO_SET_MODE, (1.0, float(SCRIPT_MODES[arg.upper()]), 0, 0, 0, 0, 0))
        if name not in table or not (t >= 0.0):
            raise ConfigError(
                f"--script item {item!r}: use arm, disarm, takeoff:ALT, alt:ALT, land, mode:NAME or failure:UNIT:TYPE "
                "at a time >= 0"
            )
        cmd, params = table[name]
        out.append((t, Command(cmd, tuple(float(p) for p in params), None, sysid, 1)))
    return out


def config_from_args(argv: list[str] | None = None):
    from .config import VehicleConfig

    args = build_parser().parse_args(argv)
    if not (0 <= args.instance <= MAX_INSTANCE):
        raise ConfigError(f"--instance {args.instance}: use 0..{MAX_INSTANCE}")
    sysid = args.sysid if args.sysid is not None else sysid_for(args.instance)
    if not 0 <= args.spin_us <= 100_000:
        raise ConfigError(f"--spin-us {args.spin_us}: use 0 (off) to 100000")
    if not (1 <= sysid <= 255):
        raise ConfigError(f"--sysid {sysid}: use 1..255")
    rate = check_rate(args.rate_hz)
    identity = parse_identity(args.identity)
    host, port = "127.0.0.1", ports(args.instance)["sim"]
    if args.sim:
        try:
            host, p = args.sim.rsplit(":", 1)
            port = int(p)
        except ValueError:
            raise ConfigError(f"--sim {args.sim!r}: expected HOST:PORT") from None
    gcs, sync = gcs_endpoints(args)
    state = Path(args.state_dir) if args.state_dir else Path("state") / f"instance-{args.instance}"
    return VehicleConfig(
        instance=args.instance,
        sysid=sysid,
        rate_hz=rate,
        realtime=args.realtime,
        sim_host=host,
        sim_port=port,
        gcs=gcs,
        log_dir=None if args.no_tlog else Path(args.log_dir),
        state_dir=state,
        run_for_s=args.run_for,
        spin_us=args.spin_us,
        script=parse_script(args.script, sysid) if args.script else [],
        signing_key=Path(args.signing_key) if args.signing_key else None,
        identity=identity,
        params=parse_params(args.param),
        gcs_sync=sync,
        gcs_sync_timeout_s=args.gcs_sync_timeout,
    )


def gcs_endpoints(args: argparse.Namespace) -> tuple[list[Endpoint], list[Endpoint]]:
    """(endpoints, the UDP endpoints whose client holds the clock): the defaults, --gcs and --gcs-sync."""
    gcs = [] if args.no_default_gcs else default_endpoints(args.instance)
    try:
        gcs += [parse_endpoint(u) for u in args.gcs]
        sync = [parse_endpoint(f"udpout:127.0.0.1:{u}" if u.strip().isdigit() else u) for u in args.gcs_sync]
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if any(ep.kind == "tcpin" for ep in sync):
        raise ConfigError("--gcs-sync: TCP clients hold the clock already; use --gcs tcpin:HOST:PORT")
    if not 0.0 <= args.gcs_sync_timeout <= 3600.0:
        raise ConfigError(f"--gcs-sync-timeout {args.gcs_sync_timeout:g}: use 0 (off) to 3600 s")
    return [ep for ep in gcs if ep not in sync], sync  # a default endpoint named by --gcs-sync is taken over


def parse_params(items: list[str]) -> dict[str, float]:
    """``['ALT_SRC_GPS=1', ...]`` → {name: value}, each checked against the table (ConfigError naming it)."""
    from autopilot.core.params import ParamSet

    out, table = {}, ParamSet()
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip().upper()
        ok, reason = table.set(name, value) if sep else (False, "expected NAME=VALUE")
        if not ok:
            raise ConfigError(f"--param {item}: {reason}")
        out[name] = table[name]
    return out


def main(argv: list[str] | None = None) -> int:
    from .vehicle import Vehicle

    try:
        cfg = config_from_args(argv)
        while True:
            try:
                vehicle = Vehicle(cfg)
            except OSError as exc:
                where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
                raise ConfigError(
                    f"cannot open{where}: {exc.strerror or exc} (another instance on these ports? try --instance)"
                ) from None
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
            print(
                f"vtol-autopilot: sysid {cfg.sysid}, {'realtime' if cfg.realtime else 'lockstep'} {cfg.rate_hz:g} Hz, "
                f"sim {cfg.sim_host}:{cfg.sim_port}, GCS "
                + ", ".join(e.url for e in cfg.gcs)
                + (f", tlog {vehicle.tlog.path}" if vehicle.tlog else ""),
                flush=True,
            )
            vehicle.run()
            if vehicle.reboot_request != "reboot":
                return 0
            print("vtol-autopilot: rebooting", flush=True)
    except ConfigError as exc:
        print(f"vtol-autopilot: {exc}", file=sys.stderr)
        return 2
