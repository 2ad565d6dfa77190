"""``vtol-gcs demo`` (``make demo``): fly takeoff to 10 m, a 5 s hold and a landing, and report on the flight.

Starts a lockstep vehicle with the project's own launcher (``python -m sim_bridge.launcher --speed 10``, a
subprocess: ground-station code never imports the simulator) on the first instance whose ports are free,
downloads the parameters (so the log holds the values flown), takes off, holds, lands, stops the vehicle and
then works only from the .tlog the autopilot wrote: the summary table comes from the same code as
``vtol-gcs analyze`` on that file, so ``vtol-gcs analyze OUT/flight.tlog`` prints the same numbers.

Writes into ``--out`` (default build/demo): ``flight.tlog``, ``flight.png``, ``summary.json`` and, under
``logs/``, the processes' own logs. Exits 0 only when the flight met the criteria (:class:`analyze.Criteria`).
"""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from . import analyze, common, flying
from .client import NoVehicle, VehicleClient
from .common import Context, GcsError, Result
from .logread import read_tlog
from .plot import plot_log
from .status import StatusTracker

NAME = "demo"
HELP = "start a lockstep vehicle, fly takeoff to 10 m, a 5 s hold and a landing, then report and plot the flight"

STOP_WAIT_S = 15.0
HOLD_SHORTFALL = 0.9  # the settled hold measured from the log must be at least this share of --hold


def add_arguments(ap) -> None:
    ap.add_argument("--out", type=Path, default=Path("build/demo"), help="output folder (default build/demo)")
    ap.add_argument("--speed", type=float, default=10.0,
                    help="lockstep speed, vehicle seconds per wall second; 0 = as fast as possible (default 10)")
    ap.add_argument("--alt", type=common.positive_float, default=10.0, help="takeoff altitude, m (default 10)")
    ap.add_argument("--hold", type=common.positive_float, default=5.0, help="hold at altitude, s of vehicle time (default 5)")
    ap.add_argument("--band", type=common.positive_float, default=2.0,
                    help="hold band, %% of the altitude: estimate and truth both inside it (default 2)")
    ap.add_argument("--instance", type=int, default=None, help="vtol-sitl instance (default: the first free of 0..9)")
    ap.add_argument("--seed", type=int, default=1, help="simulator seed (default 1)")
    ap.add_argument("--timeout", type=common.positive_float, default=300.0,
                    help="give up after this many wall-clock seconds (default 300)")
    common.add_json_option(ap)


# -- the vehicle ------------------------------------------------------------------------------------------
def instance_ports(i: int) -> dict[str, int]:
    """vtol-sitl's port plan (README "Ports"): sim 4560+10i, GCS 14550+10i, MAVSDK 14540+i, TCP 5760+10i."""
    return {"sim": 4560 + 10 * i, "gcs": 14550 + 10 * i, "mavsdk": 14540 + i, "tcp": 5760 + 10 * i}


def ports_free(i: int) -> bool:
    p = instance_ports(i)
    for kind, port in ((socket.SOCK_DGRAM, p["sim"]), (socket.SOCK_DGRAM, p["gcs"]), (socket.SOCK_DGRAM, p["mavsdk"]),
                       (socket.SOCK_STREAM, p["tcp"])):
        s = socket.socket(socket.AF_INET, kind)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        finally:
            s.close()
    return True


def pick_instance(wanted: int | None) -> int:
    if wanted is not None:
        if not (0 <= wanted <= 99) or (wanted >= 10 and wanted % 10 == 0):
            raise GcsError(f"--instance {wanted}: use 0..99 but not 10, 20, ... (see vtol-sitl --help)", 2)
        if not ports_free(wanted):
            raise GcsError(f"instance {wanted}: its ports {instance_ports(wanted)} are in use (another vehicle or GCS?)")
        return wanted
    for i in range(10):
        if ports_free(i):
            return i
    raise GcsError("no free vtol-sitl instance in 0..9: their ports are all in use")


class Vehicle:
    """The launcher subprocess (sim + autopilot) and how to stop it: SIGTERM, wait, then kill."""

    def __init__(self, instance: int, out: Path, speed: float, seed: int) -> None:
        self.instance = instance
        self.log_dir = out / "logs"
        self.state_dir = out / "state"
        for d in (self.log_dir, self.state_dir):
            shutil.rmtree(d, ignore_errors=True)  # a fresh vehicle: default parameters, one tlog
        self.log_dir.mkdir(parents=True)
        self.launcher_log = self.log_dir / "launcher.log"
        cmd = [sys.executable, "-m", "sim_bridge.launcher", "--first-instance", str(instance), "--speed", f"{speed:g}",
               "--seed", str(seed), "--log-dir", str(self.log_dir), "--state-dir", str(self.state_dir)]
        with open(self.launcher_log, "wb") as fh:
            self.proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        self.url = f"udpin:127.0.0.1:{instance_ports(instance)['gcs']}"

    def alive(self) -> bool:
        return self.proc.poll() is None

    def tail(self, lines: int = 8) -> str:
        try:
            return "\n".join(self.launcher_log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)  # the launcher stops the autopilot first, so the tlog closes
            try:
                self.proc.wait(STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(STOP_WAIT_S)

    def tlogs(self) -> list[Path]:
        return sorted(self.log_dir.glob("instance-*/*.tlog"), key=lambda p: p.stat().st_mtime)


def connect(vehicle: Vehicle, deadline: common.Deadline) -> VehicleClient:
    try:
        client = VehicleClient(vehicle.url, timeout_s=2.0)
    except (NoVehicle, OSError) as exc:
        raise GcsError(f"cannot open {vehicle.url}: {getattr(exc, 'strerror', None) or exc}", common.EXIT_NO_VEHICLE) from None
    while True:
        if not vehicle.alive():
            client.close()
            raise GcsError(f"the vehicle exited (code {vehicle.proc.returncode}) before it answered; see "
                           f"{vehicle.launcher_log}", common.EXIT_NO_VEHICLE)
        client.timeout_s = max(0.1, min(2.0, deadline.left()))
        try:
            client.connect()
            client.timeout_s = 10.0
            # If the vehicle's processes die mid-flight, say so at once instead of waiting out --timeout.
            client.watchdog = lambda: None if vehicle.alive() else (
                f"the vehicle exited (code {vehicle.proc.returncode}) during the flight; see {vehicle.log_dir}")
            return client
        except NoVehicle:
            if deadline.left() <= 0:
                client.close()
                raise GcsError(f"no heartbeat from the demo vehicle on {vehicle.url} within --timeout", common.EXIT_NO_VEHICLE)


# -- the flight -------------------------------------------------------------------------------------------
def fly(client: VehicleClient, ctx: Context, alt_m: float, hold_s: float, band_pct: float) -> dict:
    tracker = StatusTracker(client)
    phase = {"name": "connect"}

    def show(_msg) -> None:
        ctx.progress.show(tracker.line(f"demo {phase['name']:<8} "))

    client.param_list(timeout_s=min(ctx.deadline.left(), 20.0))  # the log then holds the parameter values flown
    t0_vehicle, t0_wall = client.state.time_s, time.monotonic()
    tol = band_pct / 100.0 * alt_m
    phase["name"] = "takeoff"
    up = flying.takeoff_and_hold(client, ctx.deadline, alt_m, tol, hold_s, truth=True, on_message=show)
    phase["name"] = "land"
    down = flying.land_and_wait(client, ctx.deadline, on_message=show)
    ctx.progress.show(tracker.line("demo landed   "), force=True)
    ctx.progress.done()
    wall = time.monotonic() - t0_wall
    span = client.state.time_s - t0_vehicle
    return {"takeoff": up, "land": down, "vehicle_s": span, "wall_s": wall, "speed_achieved": span / wall if wall > 0 else None}


def report(tlog: Path, out: Path, hold_s: float) -> tuple[dict, list[dict], str, dict]:
    log = read_tlog(tlog)
    metrics = analyze.analyze(log)
    checks = analyze.check(metrics, analyze.Criteria(min_hold_s=HOLD_SHORTFALL * hold_s))
    table = analyze.summary_table(metrics, checks)
    figure = plot_log(log, out / "flight.png", title=f"vtol-sitl demo: {tlog.name}", metrics=metrics)
    return metrics, checks, table, figure


def run(ctx: Context) -> Result:
    a = ctx.args
    if a.speed < 0:
        raise GcsError(f"--speed {a.speed:g}: use 0 (as fast as possible) or a positive factor", 2)
    out: Path = a.out
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("flight.tlog", "flight.png", "summary.json"):
        (out / stale).unlink(missing_ok=True)
    instance = pick_instance(a.instance)
    speed = "as fast as possible" if a.speed == 0 else f"{a.speed:g}x"
    if not ctx.json:
        ctx.err.write(f"demo: vehicle instance {instance} (sysid {instance + 1}), lockstep {speed}; "
                      f"takeoff to {a.alt:g} m, {a.hold:g} s hold, land; output in {out}/\n")
    vehicle = Vehicle(instance, out, a.speed, a.seed)
    flight, error = {}, None
    try:
        client = connect(vehicle, ctx.deadline)
        try:
            flight = fly(client, ctx, a.alt, a.hold, a.band)
        finally:
            client.close()
    except (Exception, KeyboardInterrupt) as exc:  # report what flew, then fail: the log is still worth reading
        error = exc
    finally:
        ctx.progress.done()
        vehicle.stop()
    data: dict = {"instance": instance, "speed": a.speed, "flight": flight, "out": str(out)}
    logs = vehicle.tlogs()
    if not logs:
        if error is not None:
            raise error
        raise GcsError(f"the autopilot wrote no .tlog under {vehicle.log_dir}")
    tlog = out / "flight.tlog"
    shutil.copyfile(logs[-1], tlog)
    data["tlog"] = str(tlog)
    try:
        metrics, checks, table, figure = report(tlog, out, a.hold)
    except GcsError as exc:
        if error is not None:
            raise error
        raise exc
    failed = [c["name"] for c in checks if not c["ok"]]
    data.update(metrics=metrics, checks=checks, passed=not failed and error is None, png=figure["png"])
    (out / "summary.json").write_text(json.dumps(common.jsonable(data), indent=2) + "\n")
    achieved = flight.get("speed_achieved")
    lines = [f"vtol-sitl demo: takeoff to {a.alt:g} m, {a.hold:g} s hold, landing — lockstep {speed}"
             + (f" (achieved {achieved:.1f}x: {flight['vehicle_s']:.1f} s of vehicle time in {flight['wall_s']:.1f} s)"
                if achieved else ""), "", table, "",
             f"tlog  {tlog}", f"plot  {figure['png']}", f"json  {out / 'summary.json'}",
             f"same numbers: vtol-gcs analyze {tlog} --check --min-hold {HOLD_SHORTFALL * a.hold:g}"]
    if error is not None:
        message, code, extra = common.describe_failure(error)
        data.update(extra)
        lines.append("FAILED: " + message)
        return Result(data, "\n".join(lines), ok=False, code=code, error=message)
    if failed:
        lines.append("FAILED: criteria not met: " + ", ".join(failed))
        return Result(data, "\n".join(lines), ok=False, error="criteria not met: " + ", ".join(failed))
    lines.append("PASSED: the flight met every criterion")
    return Result(data, "\n".join(lines))


def main(argv=None) -> int:
    return common.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
