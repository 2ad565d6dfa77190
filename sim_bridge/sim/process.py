"""The plant-simulator process's core: :class:`Sim` and its two loops (DESIGN.md section 3).

Binds UDP 127.0.0.1:4560+10·i and serves the latest autopilot that talks to it. Per control tick it sends
one sensor frame, SIM_STATE (truth, for logs and tests), HIL_GPS on the ticks a fix is due (5 Hz, ``--gps-delay-ms``
after the instant it describes), BATTERY_STATUS on the ticks a battery report is due (10 Hz), DISTANCE_SENSOR on
the rangefinder's ticks (20 Hz), HIL_SENSOR (the IMU, ``time_usec`` = the tick) on every tick unless ``--no-imu``,
then SCALED_PRESSURE (``time_boot_ms`` = sim time), in one datagram. The GPS, the rangefinder, the wind, the IMU and
the barometer's drift each draw from a generator of their own (:mod:`..plant.streams`), so the barometer's noise is
the same with or without them; the battery integrates its charge every tick.

Lockstep (default): send the frame for t_k, wait for HIL_ACTUATOR_CONTROLS answering t_k, integrate to
t_k+1, repeat. A lost reply is answered by re-sending the same frame after ``RESEND_S`` of wall time; a
duplicate or stale reply never advances time; a HEARTBEAT from a new address is a new autopilot, served
from the current frame. Like ArduPilot's JSON SITL backend, the frame counter is the only clock.
Realtime (``--realtime``): integrate on the wall clock and send frames at the sensor rate; the latest
command is held between replies (zero-order hold).
"""

from __future__ import annotations

import math
import time

import numpy as np

from autopilot.wire.dialect import MAV
from autopilot.wire.instance import SIM_SYSID, period_us
from autopilot.wire.simlink import SimCodec, battery_payload, distance_payload, hil_gps_payload
from autopilot.wire.spin import SpinWait  # the lockstep wait both ends of the sim link share
from sim_bridge.plant.baro import BaroConfig, Barometer
from sim_bridge.plant.battery import Battery
from sim_bridge.plant.dynamics import PlantParams, VerticalPlant
from sim_bridge.plant.gps import DelayLine, GpsReceiver
from sim_bridge.plant.imu import ImuModel
from sim_bridge.plant.injection import TYPE_NAMES, SensorFailure, baro_failure, gps_failure, rng_failure
from sim_bridge.plant.rangefinder import Rangefinder
from sim_bridge.plant.streams import BARO_DRIFT_STREAM, GPS_STREAM, INJECT_STREAM, RNG_STREAM, WIND_STREAM
from sim_bridge.plant.wind import DrydenWind, disturbance_with_wind

from .config import SimConfig
from .link import AutopilotEnd

IMU_UNITS = (MAV.FAILURE_UNIT_SENSOR_GYRO, MAV.FAILURE_UNIT_SENSOR_ACCEL, MAV.FAILURE_UNIT_SENSOR_MAG)
RESEND_S = 0.02  # wall: re-send a frame whose reply has not come (lost frame or lost reply)
BATTERY_RATE_HZ = 10.0  # battery reports (ArduPilot reads its battery monitors at 10 Hz)
BUDGET_PARTS = ("plant", "sensors", "link_out", "link_in")  # a lockstep tick's parts (vtol-bench's budget)


class Sim:
    """One simulated vehicle on its sim-link socket: ``run_lockstep()`` or ``run_realtime()``, then ``close()``."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        # Sim time counts whole microseconds: k * period_us. SCALED_PRESSURE carries it in ms (floor), the
        # actuator reply's time_usec in µs; periods are >= 2 ms, so every frame has its own millisecond.
        self.period_us = period_us(config.rate_hz)
        self.dt_s = self.period_us / 1e6
        self.field_amsl_m = config.field_amsl_m
        self.rng = np.random.default_rng(config.seed)
        faults = config.faults
        self._baro_faults = faults.baro_at if faults.baro_scheduled else None  # (failed, glitch_m) at t_s
        plant_params = PlantParams(
            mass_kg=config.mass_kg, thrust_coeff_n=config.thrust_coeff_n, drag_nspm=config.drag_nspm
        )
        disturbance = faults.disturbance()
        self.wind: DrydenWind | None = None
        if config.wind is not None and config.wind.sigma_mps > 0.0:
            self.wind = DrydenWind(np.random.default_rng([WIND_STREAM, config.seed]), config.wind, self.dt_s)
            disturbance = disturbance_with_wind(disturbance, self.wind, plant_params.drag_nspm)
        self.plant = VerticalPlant(plant_params, alt_m=config.initial_alt_m, disturbance=disturbance)
        baro = BaroConfig(noise_std_m=config.baro_noise_m, field_amsl_m=config.field_amsl_m,
                          drift_mps=config.baro_drift_mps, walk_m=config.baro_walk_m)  # fmt: skip
        self.baro = Barometer(self.rng, baro, np.random.default_rng([BARO_DRIFT_STREAM, config.seed]))
        # GPS and battery reports go out every whole number of ticks (5 Hz: every 20th tick at 100 Hz); the next
        # tick due is kept, so a tick without one pays a comparison.
        never = math.inf
        self.gps = GpsReceiver(np.random.default_rng([GPS_STREAM, config.seed]), config.gps) if config.gps else None
        self._gps_every = max(1, round(config.rate_hz / config.gps.rate_hz)) if config.gps else 0
        self._gps_next_k = 0 if self.gps else never
        self._gps_last_k = -self._gps_every
        self._gps_faults = faults.gps_at if faults.gps_scheduled else None  # (failed, silent) at t_s
        self._gps_delay = DelayLine()  # fixes measured, waiting for their latency
        self._gps_delay_k = round(config.gps.delay_ms / 1000.0 * config.rate_hz) if config.gps else 0
        rc = config.rangefinder
        self.rangefinder = Rangefinder(np.random.default_rng([RNG_STREAM, config.seed]), rc) if rc else None
        self._rng_every = max(1, round(config.rate_hz / rc.rate_hz)) if rc else 0
        self._rng_next_k = 0 if rc else never
        self.battery = Battery(config.battery) if config.battery else None
        self.imu = ImuModel(config.imu, config.seed, self.dt_s, plant_params.gravity_mps2) if config.imu else None
        self._bat_every = max(1, round(config.rate_hz / BATTERY_RATE_HZ))
        self._bat_next_k = 0 if self.battery else never
        # Injected failures (MAV_CMD_INJECT_FAILURE from the autopilot), by FAILURE_UNIT; None until the first.
        self.failures: dict[int, SensorFailure] | None = None
        self.codec = SimCodec(sysid=SIM_SYSID)
        self.link = AutopilotEnd.bind(config.host, config.port, mailboxes=config.spin_us > 0 and not config.realtime)
        self.sock = self.link.sock
        self._wall0: float | None = None  # paced lockstep: the wall time of sim time 0
        self.k = 0
        # --duration as a tick count: the first k with k·period >= duration (the loop asks every step)
        duration_s = config.duration_s
        self._end_k = math.inf if duration_s is None else math.ceil((duration_s * 1e6 - 0.5) / self.period_us)
        self.u = 0.0
        self.running = True
        self.budget_s = dict.fromkeys(BUDGET_PARTS, 0.0)  # lockstep: wall seconds per part, for vtol-bench
        self.resends = self.stale = 0  # frames sent again; replies to an earlier frame
        self.first_frame_wall: float | None = None  # wall time the first frame went to an autopilot
        self.truth_file = open(config.truth_csv, "w") if config.truth_csv else None
        if self.truth_file:
            self.truth_file.write("time_s,alt_m,climb_mps,u\n")

    @property
    def time_us(self) -> int:
        return self.k * self.period_us

    @property
    def time_ms(self) -> int:
        return self.time_us // 1000

    def _answers(self, t_us: int) -> bool:
        """True when a reply's time_usec answers the current frame (exact µs, or the frame's whole ms)."""
        return t_us == self.time_us or t_us == self.time_ms * 1000

    def frame(self) -> bytes:
        """The sensor frame for the current tick (the random draw happens here, once per tick)."""
        if self._baro_faults is not None:
            self.baro.failed, self.baro.glitch_m = self._baro_faults(self.time_ms / 1000.0)
        reading = self.baro.read(self.plant.alt_m, self.dt_s)
        p = self.plant
        k = self.k
        press = reading.press_hpa
        failures = self.failures
        if failures is not None:
            failed: float | None = failures[MAV.FAILURE_UNIT_SENSOR_BARO].apply(press, k)
            press = math.nan if failed is None else failed
        if k >= self._gps_next_k:
            self._gps_sample(k)
        gps = self._gps_delay.pop() if k >= self._gps_delay.due_k else None
        battery = self._battery_report(k) if k >= self._bat_next_k else None
        rng = self._rng_report(k) if k >= self._rng_next_k else None
        imu = self.imu
        row = None
        if imu is not None:
            imu.motors_on = self.u > 0.0  # the motors' vibration: the command held over the last tick
            row = (k * self.period_us, imu.read(p.mean_accel_mps2, k))  # time_us; the delta-v's mean
        return self.codec.sensor_frame(
            self.time_ms,
            press,
            reading.temp_c,
            self.field_amsl_m + p.alt_m,
            p.climb_mps,
            p.accel_mps2,
            gps,
            battery,
            rng,
            row,
        )

    def _gps_sample(self, k: int) -> None:
        """The fix of tick ``k`` into the delay line (HIL_GPS's payload; nothing while the receiver is silent). Its
        ``time_usec`` is the tick it is sent on: the latency is the receiver's, unknown to the autopilot."""
        receiver = self.gps
        assert receiver is not None
        self._gps_next_k = k + self._gps_every
        if self._gps_faults is not None:
            receiver.failed, receiver.silent = self._gps_faults(self.time_us / 1e6)
        fix = receiver.read(self.field_amsl_m + self.plant.alt_m, (k - self._gps_last_k) * self.dt_s)
        self._gps_last_k = k
        if self.failures is not None and fix is not None:
            fix = self.failures[MAV.FAILURE_UNIT_SENSOR_GPS].apply(fix, k)
        if fix is not None:
            due = k + self._gps_delay_k
            self._gps_delay.push(due, hil_gps_payload(due * self.period_us, *fix))

    def _rng_report(self, k: int) -> bytes | None:
        sensor = self.rangefinder
        assert sensor is not None
        self._rng_next_k = k + self._rng_every
        c = sensor.config
        d = sensor.read(self.plant.alt_m)
        if self.failures is not None:
            failed: float | None = self.failures[MAV.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR].apply(d, k)
            if failed is None:
                return None
            d = failed
        return distance_payload(self.time_ms, d, c.min_m, c.max_m, c.noise_m)

    def inject(self, unit: int, failure_type: int) -> None:
        """Apply MAV_CMD_INJECT_FAILURE to a sensor (baro, GPS, distance sensor, accelerometer, gyro, magnetometer);
        others are ignored."""
        if not 0 <= failure_type < len(TYPE_NAMES):
            return
        if unit in IMU_UNITS:
            if self.imu is not None and self.imu.failure_type(unit) != failure_type:
                self.imu.inject(unit, failure_type, self.k)
                self._announce(unit, failure_type)
            return
        if self.failures is None:
            g = np.random.default_rng([INJECT_STREAM, self.config.seed])
            rc = self.config.rangefinder
            self.failures = {
                MAV.FAILURE_UNIT_SENSOR_BARO: baro_failure(g, self.dt_s),
                MAV.FAILURE_UNIT_SENSOR_GPS: gps_failure(g, self.dt_s),
                MAV.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR: rng_failure(
                    g, self.dt_s, rc.min_m if rc else 0.0, rc.max_m if rc else 1.0
                ),
            }
        failure = self.failures.get(unit)
        if failure is not None and failure.type != failure_type:
            failure.set(failure_type, self.k)
            self._announce(unit, failure_type)

    def _announce(self, unit: int, failure_type: int) -> None:
        print(f"vtol-sim: t = {self.time_us / 1e6:.2f} s: failure unit {unit} {TYPE_NAMES[failure_type]}", flush=True)

    def _battery_report(self, k: int) -> bytes:
        battery = self.battery
        assert battery is not None
        self._bat_next_k = k + self._bat_every
        b = battery.read()
        return battery_payload(
            b.voltage_v, b.current_a, b.consumed_mah, int(round(100.0 * b.soc)), battery.config.cells
        )

    def _advance(self, u: float) -> None:
        self.u = u
        if self.truth_file:
            self.truth_file.write(f"{self.time_us / 1e6!r},{self.plant.alt_m!r},{self.plant.climb_mps!r},{u!r}\n")
        plant = self.plant
        if self.wind is not None:
            self.wind.step()
        plant.step(u, self.dt_s)
        if self.battery is not None:
            self.battery.step(plant.p.thrust_coeff_n * plant.u * plant.u, self.dt_s)  # the thrust held over the tick
        self.k += 1

    def _recv(self):
        """Yield (kind, time_usec, u, addr) for every datagram waiting."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            for kind, t_us, u in self.codec.parse(data):
                yield kind, t_us, u, addr

    def done(self) -> bool:
        return self.k >= self._end_k

    # -- lockstep ------------------------------------------------------------------------------------
    def _next_frame(self) -> bytes:
        """The next tick's frame, at its wall time when paced (``--speed`` > 0); the replies are read after."""
        t0 = time.perf_counter()
        frame = self.frame()
        self.budget_s["sensors"] += time.perf_counter() - t0
        speed, wall0 = self.config.speed, self._wall0
        if speed > 0 and wall0 is not None:
            delay = wall0 + self.time_us / 1e6 / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)  # pacing only
        return frame

    def run_lockstep(self) -> None:
        link = self.link
        # --spin-us: busy-wait for the reply before sleeping in poll(). On its own core the autopilot answers
        # sooner than a sleeping vCPU wakes; spins that keep timing out back off.
        spin = SpinWait(self.config.spin_us * 1e-6, time.perf_counter)
        ready_now = link.spin_poll()
        sock = self.sock
        frame = None
        perf, budget = time.perf_counter, self.budget_s
        while self.running and not self.done():
            if frame is None:
                frame = self._next_frame()
                if link.peer is not None:
                    t1 = perf()
                    link.send(frame)
                    budget["link_out"] += perf() - t1
            ready: object = spin.wait(ready_now) if link.peer is not None else None
            if not (ready or link.sleep(RESEND_S if link.peer is not None else 0.2)):
                if link.resend(frame, RESEND_S):
                    self.resends += 1
                continue
            t_in = perf()
            data = link.take_reply()
            if data is not None and self._take(data, link.peer, frame, t_in, False):
                frame = None
                continue
            while frame is not None:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:  # BlockingIOError: all read; anything else: nothing to read either
                    break
                if self._take(data, addr, frame, t_in):
                    frame = None  # the rest of this datagram and any queued ones wait for the next frame
                    link.upgrade()

    def _take(self, data: bytes, addr: tuple[str, int] | None, frame: bytes, t_in: float, checked: bool = True) -> bool:
        """The messages of one datagram from ``addr`` (from the mailboxes: ``checked=False``, no CRCs to check);
        True when a reply to ``frame`` advanced the plant."""
        link = self.link
        for kind, t_us, u in self.codec.parse(data, checked):
            if kind == "failure":
                self.inject(t_us, int(u))
                continue
            if addr is None:
                continue
            if kind == "heartbeat":
                if addr != link.peer:  # a new autopilot: serve it from the current frame
                    link.set_peer(addr)
                    if self._wall0 is None:
                        speed = self.config.speed
                        self._wall0 = time.monotonic() - self.time_us / 1e6 / speed if speed > 0 else 0.0
                    if self.first_frame_wall is None:
                        self.first_frame_wall = time.monotonic()
                    link.send(frame)
                continue
            if addr != link.peer:
                link.set_peer(addr)
            if not self._answers(t_us):
                self.stale += 1  # a duplicate or late reply for an earlier frame
                continue
            t1 = time.perf_counter()
            self.budget_s["link_in"] += t1 - t_in
            self._advance(u)
            self.budget_s["plant"] += time.perf_counter() - t1
            return True
        return False

    # -- realtime ------------------------------------------------------------------------------------
    def run_realtime(self) -> None:
        t0 = time.monotonic()
        while self.running and not self.done():
            deadline = t0 + self.k * self.dt_s
            now = time.monotonic()
            if deadline > now:
                # Sleep to the tick, not until a datagram: the autopilot's reply waits in the socket (the
                # command is held until the next tick either way), and the process wakes once per tick.
                time.sleep(deadline - now)
            for kind, _t_us, u, addr in self._recv():
                self.link.peer = addr
                if self.first_frame_wall is None:
                    self.first_frame_wall = time.monotonic()
                if kind == "actuator":
                    self.u = u
                elif kind == "failure":
                    self.inject(_t_us, int(u))
            frame = self.frame()
            if self.link.peer is not None:
                try:
                    self.sock.sendto(frame, self.link.peer)
                except OSError:
                    pass
            # Integrate every elapsed period so physics keeps wall time even after a late tick.
            self._advance(self.u)
            while time.monotonic() > t0 + (self.k + 1) * self.dt_s:
                self._advance(self.u)

    def close(self) -> None:
        self.link.close()
        if self.truth_file:
            self.truth_file.close()
