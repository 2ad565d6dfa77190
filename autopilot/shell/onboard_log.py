"""The onboard log: a DataFlash ``.bin`` per arming (ArduPilot's format, :mod:`autopilot.wire.dataflash`), written
from the same snapshot of the core's outputs the telemetry is built from.

Where: ``<log dir>/bin-<sysid>/``, one file per arming named as ArduPilot names them, ``00000001.BIN``,
``00000002.BIN`` …, numbers counting up across runs (the next is one past the highest on disk), and
``LASTLOG.TXT`` holding the newest number, as ArduPilot's AP_Logger_File keeps it. A log opens when the vehicle
arms (ArduPilot's default, LOG_DISARMED 0) and closes when it disarms: ArduPilot's rotate-on-disarm
(LOG_FILE_DSRMROT 1) is the only behaviour here.

What: at the start the format records, every parameter (PARM, with its default), the firmware's MSG lines and
the mode; then at :data:`LOG_RATE_HZ` of vehicle time CTUN, PIDA, XKF1 and XKV1 (the filter), BARO, IMU and VIBE
once an IMU has reported (AP_InertialSensor's rows: the newest gyro and accelerometer values, their health, the
report rate; the vibration levels and clip count as VIBRATION carries them; ArduCopter logs IMU at 25 Hz) with XKF2
(EKF3's accelerometer bias and body field), and the
sim's truth as SIM and SIMV (a MSG at the start says they are truth, never read by control; ArduPilot's SITL logs its
truth as SIM too); GPS, BAT and RFND when a new report came; MODE on a mode change; EV on arming, disarming,
take-off and touch-down; ERR when a failsafe starts (ECode 1) or clears (0), with ArduCopter's subsystem numbers.

How: :meth:`OnboardLog.run` (a vehicle-clock task) packs rows into a buffer; :meth:`OnboardLog.flush` (a
wall-clock task, between ticks) writes the buffer in one ``write``. Disk: :class:`LogFolder` keeps the folder under
LOG_MAX_MB and LOG_MAX_FILES, deleting the oldest log first and never the one being written; a log that alone
reaches the cap stops growing (its rows are counted as dropped) and is still whole and readable.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from autopilot import __version__
from autopilot.core.model import GRAVITY_MPS2
from autopilot.core.params import SPECS, ParamSet
from autopilot.core.records import FS_BARO, FS_BATT, FS_EKF, FS_GCS, FlightState, ImuHealth
from autopilot.wire import dataflash as df
from autopilot.wire.dataflash import clamp_int
from autopilot.wire.instance import HOME_LAT_DEG, HOME_LON_DEG

from .telemetry import Snapshot
from .telemetry_imu import ImuMonitor, ImuState

LOG_RATE_HZ = 10.0  # vehicle: the rows of every run (ArduCopter logs CTUN at 10 Hz)
MB = 1 << 20
# ArduPilot's LogEvent and LogErrorSubsystem numbers (AP_Logger.h).
EV_ARMED, EV_DISARMED, EV_LAND_COMPLETE, EV_NOT_LANDED = 10, 11, 18, 28
ERR_SUBSYS = ((FS_GCS, 8), (FS_BARO, 18), (FS_EKF, 16), (FS_BATT, 6))  # FAILSAFE_GCS, BARO, EKFCHECK, FAILSAFE_BATT
RFND_GOOD, RFND_OUT_OF_RANGE, ORIENT_DOWN = 4, 3, 25  # RangeFinder::Status, MAV_SENSOR_ROTATION_PITCH_270
TRUTH_NOTE = "SITL truth: SIM and SIMV rows (never read by control)"  # MSG is char[64]


class LogFolder:
    """The ``.bin`` logs of one vehicle on disk: their numbers (oldest first), sizes, and the disk cap."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)

    def file(self, number: int) -> Path:
        return self.path / f"{number:08d}.BIN"

    def numbers(self) -> list[int]:
        """The log numbers on disk, oldest (lowest) first."""
        found = []
        for entry in os.scandir(self.path):
            stem, dot, ext = entry.name.partition(".")
            # A symbolic link is not a log (it could point anywhere): neither listed nor served.
            if dot and ext == "BIN" and len(stem) == 8 and stem.isdigit() and entry.is_file(follow_symlinks=False):
                found.append(int(stem))
        return sorted(found)

    def size(self, number: int) -> int:
        try:
            return self.file(number).stat().st_size
        except OSError:
            return 0

    def new_number(self) -> int:
        numbers = self.numbers()
        number = (numbers[-1] if numbers else 0) + 1
        (self.path / "LASTLOG.TXT").write_text(f"{number}\n", encoding="ascii")
        return number

    def remove(self, number: int) -> bool:
        try:
            self.file(number).unlink()
            return True
        except OSError:
            return False

    def enforce(self, max_bytes: float, max_files: int, keep: int | None) -> list[int]:
        """Delete the oldest logs (never ``keep``, the one being written) until at most ``max_files`` remain and
        their sizes add up to at most ``max_bytes``; returns the numbers deleted."""
        numbers = self.numbers()
        sizes = {n: self.size(n) for n in numbers}
        total = sum(sizes.values())
        deleted: list[int] = []
        for n in numbers:
            if total <= max_bytes and len(numbers) - len(deleted) <= max_files:
                break
            if n == keep:
                continue
            if self.remove(n):
                deleted.append(n)
                total -= sizes[n]
        return deleted


class OnboardLog:
    """Collaborators: the folder (None: no onboard log), the parameters (the PARM rows, the caps), the snapshot
    of the vehicle the telemetry uses and the IMU's monitor (None: no IMU rows)."""

    def __init__(
        self,
        folder: LogFolder | None,
        params: ParamSet,
        snapshot: Callable[[], Snapshot],
        imu: ImuMonitor | None = None,
    ) -> None:
        self.folder, self.params, self.snapshot, self.imu = folder, params, snapshot, imu
        self.current: int | None = None  # the log being written (never deleted)
        self._file: Any = None
        self._buf: list[bytes] = []
        self._bytes = 0  # of the current log, written and buffered
        self.dropped_rows = 0  # rows not written: the current log reached LOG_MAX_MB
        self._last: tuple = ()  # (mode, state, failsafes, gps, battery) last logged
        self._thh = 0.0  # CTUN.ThH of the current log

    # -- the tasks ---------------------------------------------------------------------------------------
    def run(self) -> None:
        """Vehicle-clock task: open a log on arming, add this run's rows, close it on disarming."""
        if self.folder is None:
            return
        snap = self.snapshot()
        out = snap.out
        if self._file is None:
            if out.armed:
                self._open(snap)
            return
        self._add(_rows(snap, self._last_changes(snap), self._thh) + self._imu_rows(snap))
        if not out.armed:
            self.close()

    def message(self, text: str) -> None:
        """A STATUSTEXT said: a MSG row of the log being written (ArduPilot logs every text it sends)."""
        if self._file is not None:
            self._add(df.MSG.pack(_us(self.snapshot().time_s), text))

    def flush(self) -> None:
        """Wall-clock task: the buffered rows to disk in one write; the folder kept under its caps."""
        if self._file is None:
            return
        if self._buf:
            self._file.write(b"".join(self._buf))
            self._buf.clear()
            self._file.flush()
        if self.folder is not None:
            self.folder.enforce(self.params["LOG_MAX_MB"] * MB, int(self.params["LOG_MAX_FILES"]), self.current)

    def close(self) -> None:
        if self._file is None:
            return
        self.flush()
        self._file.close()
        self._file, self.current = None, None

    # -- inside ------------------------------------------------------------------------------------------
    def _open(self, snap: Snapshot) -> None:
        assert self.folder is not None
        folder, params = self.folder, self.params
        # Room for the new log first: the caps count it as one more file.
        folder.enforce(params["LOG_MAX_MB"] * MB, int(params["LOG_MAX_FILES"]) - 1, None)
        self.current = folder.new_number()
        self._file = open(folder.file(self.current), "wb")
        self._bytes, self.dropped_rows = 0, 0
        t_us = _us(snap.time_s)
        head = [df.log_header(df.VEHICLE_FORMATS, t_us)]
        head += [df.MSG.pack(t_us, text) for text in (f"vtol-sitl V{__version__}", "Frame: VTOL vertical axis")]
        head.append(df.MSG.pack(t_us, TRUTH_NOTE))
        head += [df.PARM.pack(t_us, name, value, SPECS[name].default) for name, value in params.items()]
        self._last = (None, FlightState.ON_GROUND, 0, None, None)  # a log opens at arming, on the ground
        self._thh = hover_throttle(params, snap.out.status.u_max)
        head.append(_rows(snap, self._last_changes(snap), self._thh) + self._imu_rows(snap))
        self._add(b"".join(head), force=True)

    def _add(self, data: bytes, force: bool = False) -> None:
        if not force and self._bytes + len(data) > self.params["LOG_MAX_MB"] * MB:
            self.dropped_rows += 1
            return
        self._buf.append(data)
        self._bytes += len(data)

    def _imu_rows(self, snap: Snapshot) -> bytes:
        """IMU and VIBE, once an IMU has reported (ArduPilot logs them from its first sample)."""
        st = self.imu.state() if self.imu is not None else None
        return b"" if st is None else imu_rows(st, snap.time_s, snap.out.status.imu)

    def _last_changes(self, snap: Snapshot) -> bytes:
        """MODE, EV, ERR for what changed since the last run; GPS and BAT for a new report."""
        out = snap.out
        t_us = _us(snap.time_s)
        mode, state, failsafes, gps, battery = self._last
        rows = []
        if out.mode != mode:
            rows.append(df.MODE.pack(t_us, int(out.mode), int(out.mode), 0))
        if mode is None:
            rows.append(df.EV.pack(t_us, EV_ARMED))
        if out.state != state:
            if out.state == FlightState.ON_GROUND:
                rows.append(df.EV.pack(t_us, EV_LAND_COMPLETE))
            elif state == FlightState.ON_GROUND:
                rows.append(df.EV.pack(t_us, EV_NOT_LANDED))
        now = int(out.status.failsafes)
        for bit, subsys in ERR_SUBSYS:
            if (now ^ failsafes) & bit:
                rows.append(df.ERR.pack(t_us, subsys, 1 if now & bit else 0))
        if not out.armed:
            rows.append(df.EV.pack(t_us, EV_DISARMED))
        if out.gps is not None and out.gps is not gps:
            rows.append(_gps_row(t_us, out.gps))
        if out.battery is not None and out.battery is not battery:
            r = out.battery.reading
            rows.append(df.BAT.pack(t_us, 0, r.voltage_v, r.voltage_v, r.current_a, r.consumed_mah, 0.0, 0.0, 0.0))
        self._last = (out.mode, out.state, now, out.gps, out.battery)
        return b"".join(rows)


def _us(time_s: float) -> int:
    return max(0, int(round(time_s * 1e6)))


def _gps_row(t_us: int, fix: Any) -> bytes:
    hdop = fix.eph / 100.0 if fix.eph != 65535 else 99.99
    return df.GPS.pack(
        t_us, 0, fix.fix_type, 0, 0, fix.satellites, hdop, fix.lat_e7 / 1e7, fix.lon_e7 / 1e7, fix.alt_amsl_m,
        0.0, 0.0, 0.0, 0.0, 1,
    )  # fmt: skip


def _finite(v: float, default: float = 0.0) -> float:
    return v if math.isfinite(v) else default


def _rows(snap: Snapshot, changes: bytes, hover: float) -> bytes:
    """One run's rows: the changes, then CTUN, PIDA, XKF1, XKV1, BARO, RFND, SIM and SIMV."""
    out = snap.out
    t_us = _us(snap.time_s)
    est, sp, terms, st, fusion = out.estimate, out.setpoint, out.terms, out.est_status, out.fusion
    home = _finite(out.status.home_amsl_m)
    u_max = out.status.u_max or 1.0
    rng_m = _finite(fusion.rng_m) if fusion is not None else 0.0
    rows = [changes]
    rows.append(df.CTUN.pack(
        t_us, 0.0, 0.0, out.u / u_max, hover, sp.alt_m, est.alt_m, _finite(out.baro_alt_m), 0.0, rng_m, 0.0,
        clamp_int("h", sp.climb_mps * 100.0), clamp_int("h", est.climb_mps * 100.0),
    ))  # fmt: skip
    if terms is not None:
        limit = 1 if terms.saturation else 0
        rows.append(df.PIDA.pack(
            t_us, sp.alt_m, est.alt_m, terms.err_alt_m, terms.p_mps2, terms.i_mps2, terms.d_mps2, terms.ff_mps2,
            1.0, 0.0, limit,
        ))  # fmt: skip
    rows.append(df.XKF1.pack(
        t_us, 0, 0.0, 0.0, 0.0, 0.0, 0.0, -est.climb_mps, -est.climb_mps, 0.0, 0.0, -est.alt_m, 0.0, 0.0, 0.0, home,
    ))  # fmt: skip
    innov = st.innovation_m if st is not None else math.nan
    sd_innov = math.sqrt(st.innovation_var_m2) if st is not None and st.innovation_var_m2 >= 0 else math.nan
    rows.append(df.XKV1.pack(
        t_us, est.alt_m, est.climb_mps, math.sqrt(max(est.var_alt_m2, 0.0)), math.sqrt(max(est.var_climb_m2s2, 0.0)),
        innov, sd_innov, st.test_ratio if st is not None else math.nan, fusion.bias_m if fusion is not None else 0.0,
        out.status.est_rejected,
    ))  # fmt: skip
    frame = snap.frame
    if frame is not None:
        rows.append(df.BARO.pack(
            t_us, 0, _finite(out.baro_alt_m), frame.press_hpa * 100.0, frame.temp_c, est.climb_mps, frame.time_ms,
            0.0, frame.temp_c, 1 if out.baro_fresh else 0,
        ))  # fmt: skip
        if math.isfinite(frame.truth_alt_m):
            rows.append(df.SIM.pack(
                t_us, 0.0, 0.0, 0.0, home + frame.truth_alt_m, HOME_LAT_DEG, HOME_LON_DEG, 1.0, 0.0, 0.0, 0.0,
            ))  # fmt: skip
            rows.append(df.SIMV.pack(t_us, frame.truth_alt_m, frame.truth_climb_mps))
    if fusion is not None and fusion.rng_heard:
        status = RFND_GOOD if math.isfinite(fusion.rng_m) else RFND_OUT_OF_RANGE
        rows.append(df.RFND.pack(t_us, 0, rng_m, status, ORIENT_DOWN))
    return b"".join(rows)


def hover_throttle(params: ParamSet, u_max: float) -> float:
    """CTUN.ThH: the hover command u_eq = sqrt(m g / k_u) as a fraction of the largest."""
    return math.sqrt(params["VEH_MASS"] * GRAVITY_MPS2 / params["VEH_KU"]) / (u_max or 1.0)


def imu_rows(st: ImuState, time_s: float, health: ImuHealth) -> bytes:
    """The IMU, VIBE and XKF2 rows of IMU state ``st`` at ``time_s``, with the core's IMU ``health``. Packed exactly
    (:meth:`~autopilot.wire.dataflash.MessageFormat.pack_exact`): each integer field is given as it is stored."""
    t_us = _us(time_s)
    (gx, gy, gz), (ax, ay, az), rate_hz = st.gyro_rps, st.accel_mps2, clamp_int("H", st.rate_hz)
    imu_row = df.IMU.pack_exact(
        t_us, 0, gx, gy, gz, ax, ay, az, 0, 0, 0.0, int(health.gyro_healthy), int(health.accel_healthy),
        rate_hz, rate_hz,
    )  # fmt: skip
    # XKF2 as EKF3 logs it: the accelerometer bias in the body frame (FRD: z is down, the core's bias is up; a
    # centi-unit field) and the body field in milligauss; no wind, earth field or drag innovations here.
    bx, by, bz = st.mag_gauss
    mx, my, mz = clamp_int("h", bx * 1000.0), clamp_int("h", by * 1000.0), clamp_int("h", bz * 1000.0)
    az_c = clamp_int("c", -health.accel_bias_mps2 * 100.0)
    xkf2 = df.XKF2.pack_exact(t_us, 0, 0, 0, az_c, 0, 0, 0, 0, 0, mx, my, mz, 0.0, 0.0, 0.0)
    vx, vy, vz = st.vibe_mps2
    clips = st.clips if st.clips <= 0xFFFFFFFF else 0xFFFFFFFF
    return imu_row + df.VIBE.pack_exact(t_us, 0, vx, vy, vz, clips) + xkf2
