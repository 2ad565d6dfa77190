"""``vtol-sim``: the plant-simulator process (DESIGN.md section 3).

Binds UDP 127.0.0.1:4560+10·i and serves the latest autopilot that talks to it. Per control tick it sends
one sensor frame, SIM_STATE (truth, for logs and tests) then SCALED_PRESSURE (``time_boot_ms`` = sim time),
in one datagram.

Lockstep (default): send the frame for t_k, wait for HIL_ACTUATOR_CONTROLS answering t_k, integrate to
t_k+1, repeat. A lost reply is answered by re-sending the same frame after ``RESEND_S`` of wall time; a
duplicate or stale reply never advances time; a HEARTBEAT from a new address is a new autopilot, served
from the current frame. Like ArduPilot's JSON SITL backend, the frame counter is the only clock.
Realtime (``--realtime``): integrate on the wall clock and send frames at the sensor rate; the latest
command is held between replies (zero-order hold).
"""

from __future__ import annotations

import argparse
import math
import selectors
import signal
import socket
import sys
import time
from pathlib import Path

import numpy as np

from .baro import BaroConfig, Barometer
from .mavcodec import SimCodec
from .plant import PlantParams, VerticalPlant

RESEND_S = 0.05
BASE_PORT = 4560


class Sim:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.period_ms = int(round(1000.0 / args.rate_hz))
        self.dt_s = self.period_ms / 1000.0
        self.rng = np.random.default_rng(args.seed)
        gust = None
        if args.gust_n:
            t0, t1, f = args.gust_at, args.gust_at + args.gust_for, args.gust_n
            gust = lambda t: f if t0 <= t < t1 else 0.0  # noqa: E731
        self.plant = VerticalPlant(PlantParams(mass_kg=args.mass), alt_m=args.initial_alt, disturbance=gust)
        self.baro = Barometer(self.rng, BaroConfig(noise_std_m=args.baro_noise, field_amsl_m=args.field_amsl))
        self.codec = SimCodec(sysid=250)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind((args.host, args.port))
        self.sock.setblocking(False)
        self.peer = None
        self.k = 0
        self.u = 0.0
        self.running = True
        self.resends = 0
        self.stale = 0
        self.truth_file = open(args.truth_csv, "w") if args.truth_csv else None
        if self.truth_file:
            self.truth_file.write("time_s,alt_m,climb_mps,u\n")

    @property
    def time_ms(self) -> int:
        return self.k * self.period_ms

    def frame(self) -> bytes:
        """The sensor frame for the current tick (the random draw happens here, once per tick)."""
        reading = self.baro.read(self.plant.alt_m, self.dt_s)
        p = self.plant
        return self.codec.sensor_frame(self.time_ms, reading.press_hpa, reading.temp_c,
                                       self.args.field_amsl + p.alt_m, p.climb_mps, p.accel_mps2)

    def _advance(self, u: float) -> None:
        self.u = u
        if self.truth_file:
            self.truth_file.write(f"{self.time_ms / 1000.0!r},{self.plant.alt_m!r},{self.plant.climb_mps!r},{u!r}\n")
        self.plant.step(u, self.dt_s)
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
        return self.args.duration is not None and self.time_ms / 1000.0 >= self.args.duration

    # -- lockstep ------------------------------------------------------------------------------------
    def run_lockstep(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.sock, selectors.EVENT_READ)
        speed = self.args.speed
        wall0 = None
        frame = None
        sent_at = 0.0
        while self.running and not self.done():
            if frame is None:
                frame = self.frame()
                if speed > 0 and wall0 is not None:
                    delay = wall0 + self.time_ms / 1000.0 / speed - time.monotonic()
                    if delay > 0:
                        sel.select(delay)  # pacing only; replies are read below
                if self.peer is not None:
                    self.sock.sendto(frame, self.peer)
                    sent_at = time.monotonic()
            timeout = RESEND_S if self.peer is not None else 0.2
            if not sel.select(timeout):
                if self.peer is not None and time.monotonic() - sent_at >= RESEND_S:
                    self.sock.sendto(frame, self.peer)  # lost frame or lost reply: the same frame again
                    sent_at = time.monotonic()
                    self.resends += 1
                continue
            for kind, t_us, u, addr in self._recv():
                if kind == "heartbeat":
                    if addr != self.peer:
                        self.peer = addr  # a new autopilot: serve it from the current frame
                        if wall0 is None:
                            wall0 = time.monotonic() - self.time_ms / 1000.0 / speed if speed > 0 else 0.0
                        self.sock.sendto(frame, self.peer)
                        sent_at = time.monotonic()
                    continue
                self.peer = addr
                if t_us != self.time_ms * 1000:
                    self.stale += 1  # a duplicate or late reply for an earlier frame
                    continue
                self._advance(u)
                frame = None
                break

    # -- realtime ------------------------------------------------------------------------------------
    def run_realtime(self) -> None:
        t0 = time.monotonic()
        while self.running and not self.done():
            deadline = t0 + self.k * self.dt_s
            now = time.monotonic()
            if deadline > now:
                sel_timeout = deadline - now
                r, _, _ = __import__("select").select([self.sock], [], [], sel_timeout)
            for kind, _t_us, u, addr in self._recv():
                self.peer = addr
                if kind == "actuator":
                    self.u = u
            frame = self.frame()
            if self.peer is not None:
                try:
                    self.sock.sendto(frame, self.peer)
                except OSError:
                    pass
            # Integrate every elapsed period so physics keeps wall time even after a late tick.
            self._advance(self.u)
            while time.monotonic() > t0 + (self.k + 1) * self.dt_s:
                self._advance(self.u)

    def close(self) -> None:
        self.sock.close()
        if self.truth_file:
            self.truth_file.close()


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vtol-sim", description="vtol-sitl plant simulator (vertical dynamics + barometer).")
    ap.add_argument("-I", "--instance", type=int, default=0, help="instance i: port 4560+10*i (default 0)")
    ap.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=None, help="bind port (default 4560+10*i)")
    ap.add_argument("--rate-hz", type=float, default=100.0, help="sensor/control rate, whole-ms period, 50-500 Hz (default 100)")
    ap.add_argument("--speed", type=float, default=0.0, help="lockstep pacing: sim seconds per wall second; 0 = as fast as possible (default)")
    ap.add_argument("--realtime", action="store_true", help="integrate on the wall clock instead of lockstep")
    ap.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    ap.add_argument("--duration", type=float, default=None, help="stop after this much sim time, s")
    ap.add_argument("--initial-alt", type=float, default=0.0, help="initial altitude above ground, m (default 0)")
    ap.add_argument("--baro-noise", type=float, default=0.1, help="baro noise std, m (default 0.1)")
    ap.add_argument("--field-amsl", type=float, default=0.0, help="ground height above sea level, m (default 0)")
    ap.add_argument("--mass", type=float, default=2.5, help="true vehicle mass, kg (default 2.5)")
    ap.add_argument("--gust-n", type=float, default=0.0, help="disturbance force, N (positive up), applied from --gust-at for --gust-for")
    ap.add_argument("--gust-at", type=float, default=0.0, help="disturbance start, sim s")
    ap.add_argument("--gust-for", type=float, default=1e9, help="disturbance duration, s")
    ap.add_argument("--truth-csv", default=None, help="write the true trajectory (float64) to this CSV")
    return ap


def check_args(args: argparse.Namespace) -> str | None:
    period_ms = 1000.0 / args.rate_hz if args.rate_hz > 0 else 0
    if not (50 <= args.rate_hz <= 500) or abs(period_ms - round(period_ms)) > 1e-9:
        return f"--rate-hz {args.rate_hz:g}: use 50-500 Hz with a whole-millisecond period (50, 100, 125, 200, 250, 500)"
    if not (math.isfinite(args.speed) and args.speed >= 0):
        return f"--speed {args.speed}: use 0 (as fast as possible) or a positive factor"
    if not (math.isfinite(args.initial_alt) and args.initial_alt >= 0):
        return f"--initial-alt {args.initial_alt}: must be >= 0"
    if not (math.isfinite(args.baro_noise) and args.baro_noise >= 0):
        return f"--baro-noise {args.baro_noise}: must be >= 0"
    if not (math.isfinite(args.mass) and args.mass > 0):
        return f"--mass {args.mass}: must be > 0"
    if args.duration is not None and not args.duration > 0:
        return f"--duration {args.duration}: must be > 0"
    return None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.port is None:
        args.port = BASE_PORT + 10 * args.instance
    err = check_args(args)
    if err:
        print(f"vtol-sim: {err}", file=sys.stderr)
        return 2
    try:
        sim = Sim(args)
    except OSError as exc:
        print(f"vtol-sim: cannot bind {args.host}:{args.port}: {exc.strerror} (another sim running? use --instance)", file=sys.stderr)
        return 2

    def stop(*_a):
        sim.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    mode = "realtime" if args.realtime else f"lockstep speed {args.speed:g}" if args.speed else "lockstep as fast as possible"
    print(f"vtol-sim: {args.host}:{args.port}, {mode}, {args.rate_hz:g} Hz, seed {args.seed}", flush=True)
    wall0 = time.monotonic()
    try:
        sim.run_realtime() if args.realtime else sim.run_lockstep()
    finally:
        sim.close()
    wall = time.monotonic() - wall0
    t = sim.time_ms / 1000.0
    print(f"vtol-sim: stopped at t = {t:.2f} s after {wall:.2f} s wall ({t / wall if wall > 0 else 0:.1f} sim s per wall s "
          f"incl. waiting for the autopilot), resends {sim.resends}, stale replies {sim.stale}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
