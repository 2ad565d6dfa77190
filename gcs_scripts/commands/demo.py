"""``vtol-gcs demo`` (``make demo``): fly takeoff to 10 m, a 5 s hold and a landing, and report on the flight.

Starts a lockstep vehicle with the project's own launcher (``python -m sim_bridge.sitl --speed 10``, a
subprocess: ground-station code never imports the simulator) on the first free instance, which the launcher
picks (``--first-free``) and announces,
downloads the parameters (so the log holds the values flown), takes off, holds, lands, stops the vehicle and
then works only from the .tlog the autopilot wrote: the summary table comes from the same code as
``vtol-gcs analyze`` on that file, so ``vtol-gcs analyze OUT/flight.tlog`` prints the same numbers.

With ``--mission FILE`` (a ``.plan`` or ``.waypoints``) it uploads that mission instead, starts it as
QGroundControl does and waits until it has been flown; the criteria are then the mission's (every item reached
within WP_ALT_ACC of its altitude, every hold honoured within a tick) plus touchdown, estimator and landing.

Writes into ``--out`` (default build/demo): ``flight.tlog``, ``flight.png``, ``summary.json`` and, under
``logs/``, the processes' own logs. Exits 0 only when the flight met the criteria (:class:`analyze.Criteria`).
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from .. import cli_support, mission_flight, procedures
from ..cli_support import Context, GcsError, Result, UsageError
from ..client import Deadline, NoVehicle, VehicleClient, mavlink
from ..logread import read_tlog
from ..mission_files import MissionFileError, MissionItem, read_mission
from ..mission_report import mission_checks, mission_report, report_table
from ..status import StatusTracker
from . import analyze
from .plot import plot_log

NAME = "demo"
HELP = "start a lockstep vehicle, fly takeoff to 10 m, a 5 s hold and a landing, then report and plot the flight"

STOP_WAIT_S = 15.0
HOLD_SHORTFALL = 0.9  # the settled hold measured from the log must be at least this share of --hold
TICK_S = 0.01  # the autopilot's default control rate, 100 Hz (DESIGN.md section 3): a hold's allowance


def add_arguments(ap) -> None:
    ap.add_argument("--out", type=Path, default=Path("build/demo"), help="output folder (default build/demo)")
    ap.add_argument(
        "--speed",
        type=float,
        default=10.0,
        help="lockstep speed, vehicle seconds per wall second; 0 = as fast as possible (default 10)",
    )
    ap.add_argument("--alt", type=cli_support.positive_float, default=10.0, help="takeoff altitude, m (default 10)")
    ap.add_argument(
        "--hold", type=cli_support.positive_float, default=5.0, help="hold at altitude, s of vehicle time (default 5)"
    )
    ap.add_argument(
        "--band",
        type=cli_support.positive_float,
        default=2.0,
        help="hold band, %% of the altitude: estimate and truth both inside it (default 2)",
    )
    ap.add_argument("--mission", type=Path, default=None, help="fly this .plan or .waypoints mission instead")
    ap.add_argument("--instance", type=int, default=None, help="vtol-sitl instance (default: the first free one)")
    ap.add_argument("--seed", type=int, default=1, help="simulator seed (default 1)")
    ap.add_argument(
        "--timeout",
        type=cli_support.positive_float,
        default=300.0,
        help="give up after this many wall-clock seconds (default 300)",
    )
    cli_support.add_json_option(ap)


# -- the vehicle ------------------------------------------------------------------------------------------
# vtol-sitl announces each vehicle it starts; the demo connects where the announcement says.
ANNOUNCED = re.compile(r"^instance (\d+): sysid (\d+); MAVProxy --master=(\S+);")


class Vehicle:
    """The launcher subprocess (sim + autopilot) and how to stop it: SIGTERM, wait, then kill. Its output is
    copied to ``launcher.log``; its announcement of the vehicle gives ``instance``, ``sysid`` and ``url``."""

    def __init__(self, instance: int | None, out: Path, speed: float, seed: int) -> None:
        self.instance: int | None = None
        self.sysid: int | None = None
        self.url: str | None = None
        self._announced = threading.Event()
        self.log_dir = out / "logs"
        self.state_dir = out / "state"
        for d in (self.log_dir, self.state_dir):
            shutil.rmtree(d, ignore_errors=True)  # a fresh vehicle: default parameters, one tlog
        self.log_dir.mkdir(parents=True)
        self.launcher_log = self.log_dir / "launcher.log"
        where = ["--first-instance", str(instance)] if instance is not None else ["--first-free"]
        cmd = [
            sys.executable,
            "-m",
            "sim_bridge.sitl",
            *where,
            "--speed",
            f"{speed:g}",
            "--seed",
            str(seed),
            "--log-dir",
            str(self.log_dir),
            "--state-dir",
            str(self.state_dir),
        ]
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True, errors="replace"
        )
        self._copier = threading.Thread(target=self._copy_output, daemon=True)
        self._copier.start()

    def _copy_output(self) -> None:
        with open(self.launcher_log, "w") as log:
            for line in self.proc.stdout:
                log.write(line)
                log.flush()
                m = ANNOUNCED.match(line)
                if m and not self._announced.is_set():
                    self.instance, self.sysid, self.url = int(m[1]), int(m[2]), m[3]
                    self._announced.set()
        self._announced.set()  # the launcher ended (before announcing, if url is still None)

    def wait_started(self, deadline: Deadline) -> None:
        """Until the launcher has announced the vehicle; a launcher that exits or stays silent is an error."""
        if not self._announced.wait(max(deadline.left(), 0.0)):
            raise GcsError(
                f"vtol-sitl announced no vehicle within --timeout; see {self.launcher_log}", cli_support.EXIT_NO_VEHICLE
            )
        if self.url is None:
            self.proc.wait(STOP_WAIT_S)
            self._copier.join(STOP_WAIT_S)
            # vtol-sitl exits 2 when it refuses its arguments (a bad or busy --instance): a usage error here too.
            code = cli_support.EXIT_USAGE if self.proc.returncode == 2 else cli_support.EXIT_NO_VEHICLE
            raise GcsError(f"vtol-sitl did not start (code {self.proc.returncode}): {self.tail(1)}", code)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def exited(self, when: str, see: Path) -> str | None:
        """None while the launcher runs; once it has exited, a line saying so (a :class:`VehicleClient` watchdog)."""
        if self.alive():
            return None
        return f"the vehicle exited (code {self.proc.returncode}) {when}; see {see}"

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
        self._copier.join(STOP_WAIT_S)  # the rest of its output into launcher.log

    def tlogs(self) -> list[Path]:
        return sorted(self.log_dir.glob("instance-*/*.tlog"), key=lambda p: p.stat().st_mtime)


def connect(vehicle: Vehicle, deadline: Deadline) -> VehicleClient:
    """A client on the link the launcher announced, through the client's connect loop: it waits for the vehicle's
    heartbeat until the deadline, and gives up at once if the launcher exits first."""
    client = VehicleClient(vehicle.url, deadline=deadline)
    client.watchdog = lambda: vehicle.exited("before it answered", vehicle.launcher_log)
    try:
        client.connect()
    except NoVehicle as exc:
        client.close()
        if exc.waiting_for == "heartbeat":
            raise GcsError(
                f"no heartbeat from the demo vehicle on {vehicle.url} within --timeout", cli_support.EXIT_NO_VEHICLE
            ) from None
        raise
    except BaseException:
        client.close()
        raise
    # If the vehicle's processes die mid-flight, say so at once instead of waiting out --timeout.
    client.watchdog = lambda: vehicle.exited("during the flight", vehicle.log_dir)
    return client


# -- the flight -------------------------------------------------------------------------------------------
def fly(client: VehicleClient, ctx: Context, alt_m: float, hold_s: float, band_pct: float) -> dict:
    tracker = StatusTracker(client)
    phase = {"name": "connect"}

    def show(_msg) -> None:
        ctx.progress.show(tracker.line(f"demo {phase['name']:<8} "))

    client.param_list(timeout_s=min(ctx.deadline.left(), 20.0))  # the log then holds the parameter values flown
    t0_vehicle, t0_wall = client.vehicle_time(), time.monotonic()
    tol = band_pct / 100.0 * alt_m
    phase["name"] = "takeoff"
    up = procedures.takeoff_and_hold(client, alt_m, tol, hold_s, truth=True, on_message=show)
    phase["name"] = "land"
    down = procedures.land_and_wait(client, on_message=show)
    ctx.progress.show(tracker.line("demo landed   "), force=True)
    ctx.progress.done()
    return {"takeoff": up, "land": down, **_pace(client, t0_vehicle, t0_wall)}


def _pace(client: VehicleClient, t0_vehicle: float, t0_wall: float) -> dict:
    """Vehicle and wall time since (``t0_vehicle``, ``t0_wall``) and the speed achieved."""
    wall = time.monotonic() - t0_wall
    span = client.state.time_s - t0_vehicle
    return {"vehicle_s": span, "wall_s": wall, "speed_achieved": span / wall if wall > 0 else None}


def fly_mission(client: VehicleClient, ctx: Context, items: list[MissionItem]) -> dict:
    """Upload ``items``, start them (GUIDED, arm, MISSION_START) and wait until the mission has been flown."""
    client.param_list(timeout_s=min(ctx.deadline.left(), 20.0))
    # The estimate at the tick rate: the log then holds its value in the very tick each item is reached.
    client.set_message_rate(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1.0 / TICK_S)
    t0_vehicle, t0_wall = client.vehicle_time(), time.monotonic()
    client.mission_upload(items)
    flown = mission_flight.start_and_fly(client, items, on_progress=lambda line: ctx.progress.show("demo " + line))
    ctx.progress.done()
    return {"mission": flown, **_pace(client, t0_vehicle, t0_wall)}


def report(tlog: Path, out: Path, hold_s: float, mission: bool = False) -> tuple[dict, list[dict], str, dict]:
    log = read_tlog(tlog)
    metrics = analyze.analyze(log)
    if mission:
        per_item = mission_report(log)
        checks = analyze.check(metrics, analyze.Criteria())
        checks = [c for c in checks if c["name"] in ("est_alt_rms_m", "touchdown_speed_mps", "landed_disarmed")]
        checks += mission_checks(per_item, log.param("WP_ALT_ACC"), TICK_S)
        metrics["mission"] = per_item
        table = analyze.summary_table(metrics, checks)
        table += "\n\n" + report_table(per_item, checks) if per_item else ""
    else:
        checks = analyze.check(metrics, analyze.Criteria(min_hold_s=HOLD_SHORTFALL * hold_s))
        table = analyze.summary_table(metrics, checks)
    figure = plot_log(log, out / "flight.png", title=f"vtol-sitl demo: {tlog.name}", metrics=metrics)
    return metrics, checks, table, figure


def _read_items(a) -> list[MissionItem] | None:
    """The ``--mission`` file's items (None without one); a bad file is a usage error."""
    if a.mission is None:
        return None
    try:
        return read_mission(a.mission).items
    except MissionFileError as exc:
        raise UsageError(str(exc)) from None


def _fly_vehicle(
    ctx: Context, vehicle: Vehicle, items: list[MissionItem] | None, intro: str
) -> tuple[dict, BaseException | None]:
    """Start ``vehicle``, fly the demo on it, stop it: (what flew, the error that stopped it or None)."""
    a = ctx.args
    flight, error = {}, None
    try:
        cli_support.waiting(ctx, f"vtol-sitl to start a vehicle (its output: {vehicle.launcher_log})")
        vehicle.wait_started(ctx.deadline)
        if not ctx.json:
            ctx.err.write(f"demo: vehicle instance {vehicle.instance} (sysid {vehicle.sysid}), {intro}\n")
        cli_support.waiting(ctx, f"a heartbeat from the demo vehicle on {vehicle.url}")
        client = connect(vehicle, ctx.deadline)
        try:
            flight = fly_mission(client, ctx, items) if items else fly(client, ctx, a.alt, a.hold, a.band)
        finally:
            client.close()
    except (Exception, KeyboardInterrupt) as exc:  # report what flew, then fail: the log is still worth reading
        error = exc
    finally:
        ctx.progress.done()
        vehicle.stop()
    return flight, error


def _keep_tlog(vehicle: Vehicle, out: Path, error: BaseException | None) -> Path:
    """The vehicle's last .tlog copied to ``out/flight.tlog``; without one, the flight's error or a GcsError."""
    logs = vehicle.tlogs()
    if not logs:
        if error is not None:
            raise error
        raise GcsError(f"the autopilot wrote no .tlog under {vehicle.log_dir}")
    tlog = out / "flight.tlog"
    shutil.copyfile(logs[-1], tlog)
    return tlog


def _text(what: str, speed: str, flight: dict, table: str, tlog: Path, png: str, out: Path, tail: str) -> list[str]:
    achieved = flight.get("speed_achieved")
    return [
        f"vtol-sitl demo: {what} — lockstep {speed}"
        + (
            f" (achieved {achieved:.1f}x: {flight['vehicle_s']:.1f} s of vehicle time in {flight['wall_s']:.1f} s)"
            if achieved
            else ""
        ),
        "",
        table,
        "",
        f"tlog  {tlog}",
        f"plot  {png}",
        f"json  {out / 'summary.json'}",
        f"same numbers: vtol-gcs analyze {tlog}" + tail,
    ]


def run(ctx: Context) -> Result:
    a = ctx.args
    if a.speed < 0:
        raise UsageError(f"--speed {a.speed:g}: use 0 (as fast as possible) or a positive factor")
    out: Path = a.out
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("flight.tlog", "flight.png", "summary.json"):
        (out / stale).unlink(missing_ok=True)
    speed = "as fast as possible" if a.speed == 0 else f"{a.speed:g}x"
    items = _read_items(a)
    what = f"mission {a.mission}" if items else f"takeoff to {a.alt:g} m, {a.hold:g} s hold, land"
    vehicle = Vehicle(a.instance, out, a.speed, a.seed)
    flight, error = _fly_vehicle(ctx, vehicle, items, f"lockstep {speed}; {what}; output in {out}/")
    data: dict = {"instance": vehicle.instance, "speed": a.speed, "flight": flight, "out": str(out)}
    tlog = _keep_tlog(vehicle, out, error)
    data["tlog"] = str(tlog)
    try:
        metrics, checks, table, figure = report(tlog, out, a.hold, mission=bool(items))
    except GcsError as exc:
        if error is not None:
            raise error from exc
        raise
    failed = [c["name"] for c in checks if not c["ok"]]
    data.update(metrics=metrics, checks=checks, passed=not failed and error is None, png=figure["png"])
    (out / "summary.json").write_text(json.dumps(cli_support.jsonable(data), indent=2) + "\n")
    tail = "" if items else f" --check --min-hold {HOLD_SHORTFALL * a.hold:g}"
    lines = _text(what, speed, flight, table, tlog, figure["png"], out, tail)
    if error is not None:
        message, code, extra = cli_support.describe_failure(error)
        data.update(extra)
        lines.append("FAILED: " + message)
        return Result(data, "\n".join(lines), ok=False, code=code, error=message)
    if failed:
        lines.append("FAILED: criteria not met: " + ", ".join(failed))
        return Result(data, "\n".join(lines), ok=False, error="criteria not met: " + ", ".join(failed))
    lines.append("PASSED: the flight met every criterion")
    return Result(data, "\n".join(lines))


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
