"""The onboard log (autopilot/shell/onboard_log.py): a .bin per arming from a flown closed loop, read back with
pymavlink's DFReader; its disk caps (LOG_MAX_MB, LOG_MAX_FILES)."""

from __future__ import annotations

import math

import pytest
from pymavlink.DFReader import DFReader_binary

from autopilot.core.params import SPECS, ParamSet
from autopilot.core.records import FlightState, ImuHealth, ImuSample, Mode
from autopilot.shell.onboard_log import EV_ARMED, EV_DISARMED, MB, TRUTH_NOTE, LogFolder, OnboardLog
from autopilot.shell.scheduler import LoopStats
from autopilot.shell.simlink import SensorFrame
from autopilot.shell.telemetry import Snapshot
from autopilot.shell.telemetry_imu import ImuMonitor
from autopilot.wire import dataflash as df
from sim_bridge.batch.closed_loop import ClosedLoop

pytestmark = pytest.mark.unit

RATE_HZ = 100.0
LOG_HZ, FLUSH_HZ = 10.0, 2.0  # the log task's rate (vehicle time) and the flush's (wall time, here the tick clock)


class Flight:
    """A closed loop with the onboard log driven as the vehicle's scheduler drives it (every 10th tick, flushed
    every 50th); its snapshot carries a sensor frame with the plant's truth, as the sim's does."""

    def __init__(
        self, tmp_path, params: ParamSet | None = None, seed: int = 5, rate_hz: float = RATE_HZ, imu: bool = False
    ) -> None:
        self.params = params or ParamSet()
        self.rate_hz = rate_hz
        self.every, self.flush_every = round(rate_hz / LOG_HZ), round(rate_hz / FLUSH_HZ)
        self.loop = ClosedLoop(self.params, seed=seed, rate_hz=rate_hz)
        self.folder = LogFolder(tmp_path / "bin-1")
        # An IMU report per tick (the specific force of the plant, FRD, with a 37 Hz vibration) when asked for.
        self.imu = ImuMonitor() if imu else None
        self.acc_z: dict[int, float] = {}  # TimeUS -> the zacc reported at the log's rows
        self.log = OnboardLog(self.folder, self.params, self.snapshot, self.imu)
        self.stats = LoopStats(1.0 / rate_hz)
        self.truth: dict[int, float] = {}  # TimeUS -> the plant's altitude at the log's rows
        self.est: dict[int, float] = {}

    def snapshot(self) -> Snapshot:
        loop, out = self.loop, self.loop.core.outputs()
        plant = loop.plant
        t_us = int(round(out.time_s * 1e6))
        frame = SensorFrame(int(out.time_s * 1000), 1000.0, 15.0, plant.alt_m, plant.climb_mps, (), t_us)
        self.truth[t_us], self.est[t_us] = plant.alt_m, out.estimate.alt_m
        return Snapshot(out.time_s, out, frame, self.stats)

    def run_for(self, seconds: float) -> None:
        for _ in range(int(round(seconds * self.rate_hz))):
            self.loop.tick()
            if self.imu is not None:
                t = self.loop.core.time_s  # the tick's time, as the sim stamps its report
                zacc = -9.81 + 0.5 * math.sin(2 * math.pi * 37.0 * t)
                self.acc_z[int(round(t * 1e6))] = zacc
                self.imu.observe(ImuSample(t, 0.0, 0.0, zacc, 0.001, 0.0, 0.0, 0.2, 0.0, 0.4, 0b111_111_111))
            if self.loop.k % self.every == 0:
                self.log.run()
            if self.loop.k % self.flush_every == 0:
                self.log.flush()

    def fly(self, alt_m: float = 4.0) -> None:
        """Arm, climb to ``alt_m``, hold, land and disarm (auto-disarm after landing)."""
        core = self.loop.core
        self.run_for(3.0)  # baro zeroed, estimator converged
        assert core.arm().ok, core.prearm_failures()
        assert core.takeoff(alt_m).ok
        self.run_for(12.0)
        assert core.state == FlightState.IN_AIR
        assert core.land().ok
        for _ in range(40):
            self.run_for(1.0)
            if not core.armed:
                break
        assert not core.armed
        self.run_for(0.2)


def _read(path) -> DFReader_binary:
    return DFReader_binary(str(path))


def _all(reader, kind: str) -> list:
    reader.rewind()
    out = []
    while (m := reader.recv_match(type=kind)) is not None:
        out.append(m)
    return out


def test_a_flight_is_one_bin_that_dfreader_reads(tmp_path) -> None:
    flight = Flight(tmp_path)
    flight.fly()
    assert flight.folder.numbers() == [1] and flight.log.current is None
    assert (flight.folder.path / "LASTLOG.TXT").read_text().strip() == "1"
    reader = _read(flight.folder.file(1))
    ctun = _all(reader, "CTUN")
    assert len(ctun) > 150  # 10 Hz over the flight
    # CTUN.Alt is the estimate and SIMV.Alt the plant's truth at the row's time (float32 in the log).
    for m in ctun:
        assert m.Alt == pytest.approx(flight.est[m.TimeUS], abs=1e-5)
    simv = _all(reader, "SIMV")
    assert len(simv) == len(ctun)
    for m in simv:
        assert m.Alt == pytest.approx(flight.truth[m.TimeUS], abs=1e-5)
    assert max(m.Alt for m in ctun) == pytest.approx(4.0, abs=0.3)
    parm = {m.Name: (m.Value, m.Default) for m in _all(reader, "PARM")}
    assert parm.keys() == SPECS.keys()
    assert parm["ALT_KP"] == pytest.approx((flight.params["ALT_KP"], SPECS["ALT_KP"].default))
    events = [m.Id for m in _all(reader, "EV")]
    assert events[0] == EV_ARMED and events[-1] == EV_DISARMED
    modes = [m.Mode for m in _all(reader, "MODE")]
    assert modes[0] == int(Mode.GUIDED) and int(Mode.LAND) in modes
    assert TRUTH_NOTE in [m.Message for m in _all(reader, "MSG")]
    for kind in ("XKF1", "XKV1", "BARO", "SIM"):
        assert len(_all(reader, kind)) == len(ctun), kind
    assert len(ctun) - 2 <= len(_all(reader, "PIDA")) <= len(ctun)  # none while the controller is idle (disarmed)


def test_imu_and_vibe_rows_as_ardupilot_logs_them(tmp_path) -> None:
    flight = Flight(tmp_path, imu=True)
    flight.fly()
    reader = _read(flight.folder.file(1))
    ctun, imu, vibe = _all(reader, "CTUN"), _all(reader, "IMU"), _all(reader, "VIBE")
    assert len(imu) == len(vibe) == len(ctun) > 150
    for m in imu:
        assert m.AccZ == pytest.approx(flight.acc_z[m.TimeUS], abs=1e-5)  # the newest report at the row's time
        assert (m.I, m.GyrX, m.AccX, m.GHz, m.AHz) == (0, pytest.approx(0.001), 0.0, 100, 100)
    # The 0.5 m/s² 37 Hz vibration: its RMS through the 5 Hz floor's high-pass (discrete, at 100 Hz), once settled.
    a = 0.01 / (0.01 + 1 / (2 * math.pi * 5.0))
    z1 = complex(math.cos(2 * math.pi * 0.37), -math.sin(2 * math.pi * 0.37))
    rms = 0.5 / math.sqrt(2) * abs(1 - a / (1 - (1 - a) * z1))
    assert [m.VibeZ for m in vibe[20:]] == pytest.approx([rms] * (len(vibe) - 20), rel=0.05)
    assert all(m.VibeX == 0.0 and m.Clip == 0 for m in vibe)
    xkf2 = _all(reader, "XKF2")
    assert len(xkf2) == len(imu) and all((m.MX, m.MZ, m.AZ) == (200, 400, 0.0) for m in xkf2)  # mGauss; no bias yet
    assert Flight(tmp_path / "no-imu").fly() is None and not _all(_read(tmp_path / "no-imu/bin-1/00000001.BIN"), "IMU")


def test_each_arming_gets_the_next_number(tmp_path) -> None:
    flight = Flight(tmp_path)
    flight.fly()
    flight.fly(3.0)
    assert flight.folder.numbers() == [1, 2]
    assert (flight.folder.path / "LASTLOG.TXT").read_text().strip() == "2"
    assert max(m.Alt for m in _all(_read(flight.folder.file(2)), "CTUN")) == pytest.approx(3.0, abs=0.3)


def test_no_log_while_disarmed(tmp_path) -> None:
    flight = Flight(tmp_path)
    flight.run_for(5.0)
    assert flight.folder.numbers() == []


def test_log_max_files_keeps_the_newest(tmp_path) -> None:
    params = ParamSet({"LOG_MAX_FILES": 2})
    flight = Flight(tmp_path, params)
    for _ in range(3):
        flight.fly(2.0)
    assert flight.folder.numbers() == [2, 3]
    for n in (2, 3):
        assert _all(_read(flight.folder.file(n)), "CTUN")


def test_log_max_mb_deletes_the_oldest_never_the_current(tmp_path) -> None:
    params = ParamSet({"LOG_MAX_MB": 1.0})
    flight = Flight(tmp_path, params)
    for n in (1, 2, 3):  # older logs of 0.4 MB each
        flight.folder.file(n).write_bytes(b"\0" * int(0.4 * MB))
    flight.fly(2.0)
    numbers = flight.folder.numbers()
    assert numbers[-1] == 4 and 1 not in numbers
    total = sum(flight.folder.size(n) for n in numbers)
    assert total <= 1.0 * MB


def test_a_log_alone_at_the_cap_stops_growing_and_stays_readable(tmp_path) -> None:
    flight = Flight(tmp_path, ParamSet({"LOG_MAX_MB": 1.0}))
    core = flight.loop.core
    flight.run_for(3.0)
    assert core.arm().ok and core.takeoff(3.0).ok
    flight.run_for(420.0)  # about 3 kB a second: more than the cap
    assert flight.log.dropped_rows > 0 and flight.log.current == 1
    flight.log.flush()
    assert 0.9 * MB < flight.folder.size(1) <= 1.0 * MB
    ctun = _all(_read(flight.folder.file(1)), "CTUN")
    assert ctun and ctun[-1].TimeUS < int(flight.loop.time_s * 1e6)


def test_xkf2_carries_the_filters_accelerometer_bias_in_the_body_frame(tmp_path) -> None:
    flight = Flight(tmp_path, imu=True)
    flight.run_for(1.0)
    snap = flight.snapshot()
    health = ImuHealth(True, True, True, True, True, True, True, 0.07)  # the core's estimate: +0.07 m/s² up
    snap = snap._replace(out=snap.out._replace(status=snap.out.status._replace(imu=health)))
    path = tmp_path / "rows.BIN"
    path.write_bytes(df.log_header(df.VEHICLE_FORMATS) + flight.log._imu_rows(snap))
    reader = _read(path)
    (xkf2,) = _all(reader, "XKF2")
    (imu,) = _all(reader, "IMU")
    assert xkf2.AZ == pytest.approx(-0.07) and (xkf2.AX, xkf2.AY) == (0.0, 0.0)  # body z is down
    assert (imu.GH, imu.AH) == (1, 1)
