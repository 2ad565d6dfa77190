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
import functools
import json
import math
import os
import resource
import select
import signal
import socket
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one draw a tick: BLAS threads only cost (see autopilot cli)
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from autopilot.core.spin import SpinWait  # noqa: E402  (a pure helper shared with the autopilot's loop)

from .baro import BaroConfig, Barometer  # noqa: E402
from .mavcodec import SimCodec  # noqa: E402
from .plant import PlantParams, VerticalPlant  # noqa: E402

RESEND_S = 0.02  # wall: re-send a frame whose reply has not come (lost frame or lost reply)
BASE_PORT = 4560


class Sim:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        # Sim time counts whole microseconds: k * period_us. SCALED_PRESSURE carries it in ms (floor), the
        # actuator reply's time_usec in µs; periods are >= 2 ms, so every frame has its own millisecond.
        self.period_us = period_us(args.rate_hz)
        self.dt_s = self.period_us / 1e6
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
        # --duration as a tick count: the first k with k·period >= duration (the loop asks every step)
        self._end_k = math.inf if args.duration is None else math.ceil((args.duration * 1e6 - 0.5) / self.period_us)
        self.u = 0.0
        self.running = True
        self.resends = 0
        self.stale = 0
        self.first_frame_wall: float | None = None  # wall time the first frame went to an autopilot
        self.truth_file = open(args.truth_csv, "w") if args.truth_csv else None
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
        self._apply_faults(self.time_ms / 1000.0)
        reading = self.baro.read(self.plant.alt_m, self.dt_s)
        p = self.plant
        return self.codec.sensor_frame(
            self.time_ms, reading.press_hpa, reading.temp_c, self.args.field_amsl + p.alt_m, p.climb_mps, p.accel_mps2
        )

    def _apply_faults(self, t_s: float) -> None:
        """Barometer faults on sim time: --baro-fail-at/--baro-fail-for, --baro-glitch-at/-m/-for."""
        a = self.args
        self.baro.failed = a.baro_fail_at is not None and a.baro_fail_at <= t_s < a.baro_fail_at + a.baro_fail_for
        in_glitch = a.baro_glitch_at is not None and a.baro_glitch_at <= t_s < a.baro_glitch_at + a.baro_glitch_for
        self.baro.glitch_m = a.baro_glitch_m if in_glitch else 0.0

    def _advance(self, u: float) -> None:
        self.u = u
        if self.truth_file:
            self.truth_file.write(f"{self.time_us / 1e6!r},{self.plant.alt_m!r},{self.plant.climb_mps!r},{u!r}\n")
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
        return self.k >= self._end_k

    # -- lockstep ------------------------------------------------------------------------------------
    def run_lockstep(self) -> None:
        poller = select.poll()  # one fd: poll() directly, without the selectors layer (a step costs ~100 µs)
        poller.register(self.sock, select.POLLIN)
        sock, parse = self.sock, self.codec.parse
        speed = self.args.speed
        # --spin-us: busy-wait for the reply before sleeping in poll(). On its own core the autopilot answers in
        # ~50 µs, and a sleeping vCPU takes ~40 µs to wake; spins that keep timing out back off.
        spin = SpinWait(self.args.spin_us * 1e-6, time.perf_counter)
        poll_now = functools.partial(poller.poll, 0)
        wall0 = None
        frame = None
        sent_at = 0.0
        while self.running and not self.done():
            if frame is None:
                frame = self.frame()
                if speed > 0 and wall0 is not None:
                    delay = wall0 + self.time_us / 1e6 / speed - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)  # pacing only; replies are read below
                if self.peer is not None:
                    sock.sendto(frame, self.peer)
                    sent_at = time.monotonic()
            ready = spin.wait(poll_now) if self.peer is not None else None
            if not (ready or poller.poll(1000.0 * (RESEND_S if self.peer is not None else 0.2))):
                if self.peer is not None and time.monotonic() - sent_at >= RESEND_S:
                    sock.sendto(frame, self.peer)  # lost frame or lost reply: the same frame again
                    sent_at = time.monotonic()
                    self.resends += 1
                continue
            while frame is not None:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:  # BlockingIOError: all read; anything else: nothing to read either
                    break
                for kind, t_us, u in parse(data):
                    if kind == "heartbeat":
                        if addr != self.peer:
                            self.peer = addr  # a new autopilot: serve it from the current frame
                            if wall0 is None:
                                wall0 = time.monotonic() - self.time_us / 1e6 / speed if speed > 0 else 0.0
                            if self.first_frame_wall is None:
                                self.first_frame_wall = time.monotonic()
                            sock.sendto(frame, self.peer)
                            sent_at = time.monotonic()
                        continue
                    self.peer = addr
                    if not self._answers(t_us):
                        self.stale += 1  # a duplicate or late reply for an earlier frame
                        continue
                    self._advance(u)
                    frame = None  # the rest of this datagram and any queued ones wait for the next frame
                    break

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
                self.peer = addr
                if self.first_frame_wall is None:
                    self.first_frame_wall = time.monotonic()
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
    ap = argparse.ArgumentParser(
        prog="vtol-sim", description="vtol-sitl plant simulator (vertical dynamics + barometer)."
    )
    ap.add_argument("-I", "--instance", type=int, default=0, help="instance i: port 4560+10*i (default 0)")
    ap.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=None, help="bind port (default 4560+10*i)")
    ap.add_argument(
        "--rate-hz", type=float, default=100.0, help="sensor/control rate, whole-µs period, 50-500 Hz (default 100)"
    )
    ap.add_argument(
        "--speed",
        type=float,
        default=0.0,
        help="lockstep pacing: sim seconds per wall second; 0 = as fast as possible (default)",
    )
    ap.add_argument("--realtime", action="store_true", help="integrate on the wall clock instead of lockstep")
    ap.add_argument(
        "--spin-us",
        type=int,
        default=0,
        metavar="US",
        help="lockstep: busy-wait up to US µs for each reply before sleeping (needs its own core; default 0)",
    )
    ap.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    ap.add_argument("--duration", type=float, default=None, help="stop after this much sim time, s")
    ap.add_argument("--initial-alt", type=float, default=0.0, help="initial altitude above ground, m (default 0)")
    ap.add_argument("--baro-noise", type=float, default=0.1, help="baro noise std, m (default 0.1)")
    ap.add_argument("--field-amsl", type=float, default=0.0, help="ground height above sea level, m (default 0)")
    ap.add_argument("--mass", type=float, default=2.5, help="true vehicle mass, kg (default 2.5)")
    ap.add_argument(
        "--gust-n",
        type=float,
        default=0.0,
        help="disturbance force, N (positive up), applied from --gust-at for --gust-for",
    )
    ap.add_argument("--gust-at", type=float, default=0.0, help="disturbance start, sim s")
    ap.add_argument("--gust-for", type=float, default=1e9, help="disturbance duration, s")
    ap.add_argument("--truth-csv", default=None, help="write the true trajectory (float64) to this CSV")
    ap.add_argument(
        "--baro-fail-at", type=float, default=None, help="fault: the barometer gives no reading from this sim time, s"
    )
    ap.add_argument("--baro-fail-for", type=float, default=1e9, help="fault: ... for this long, s (default: for ever)")
    ap.add_argument(
        "--baro-glitch-at",
        type=float,
        default=None,
        help="fault: add --baro-glitch-m to the baro from this sim time, s",
    )
    ap.add_argument("--baro-glitch-m", type=float, default=20.0, help="fault: glitch size, m (default 20)")
    ap.add_argument("--baro-glitch-for", type=float, default=1.0, help="fault: glitch duration, s (default 1)")
    return ap


def period_us(rate_hz: float) -> int:
    return int(round(1e6 / rate_hz))


def rate_ok(rate_hz: float) -> bool:
    """50-500 Hz with a period of a whole number of microseconds (e.g. 100, 250, 400: 2500 µs)."""
    if not (math.isfinite(rate_hz) and 50.0 <= rate_hz <= 500.0):
        return False
    p = 1e6 / rate_hz
    return abs(p - round(p)) <= 1e-6


def check_args(args: argparse.Namespace) -> str | None:
    if not rate_ok(args.rate_hz):
        return (
            f"--rate-hz {args.rate_hz:g}: use 50-500 Hz with a whole-microsecond period "
            "(e.g. 50, 100, 200, 250, 400, 500)"
        )
    if not 0 <= args.spin_us <= 100_000:
        return f"--spin-us {args.spin_us}: use 0 (off) to 100000"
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
        print(
            f"vtol-sim: cannot bind {args.host}:{args.port}: {exc.strerror} (another sim running? use --instance)",
            file=sys.stderr,
        )
        return 2

    def stop(*_a):
        sim.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    mode = (
        "realtime"
        if args.realtime
        else f"lockstep speed {args.speed:g}"
        if args.speed
        else "lockstep as fast as possible"
    )
    print(f"vtol-sim: {args.host}:{args.port}, {mode}, {args.rate_hz:g} Hz, seed {args.seed}", flush=True)
    wall0 = time.monotonic()
    try:
        sim.run_realtime() if args.realtime else sim.run_lockstep()
    finally:
        sim.close()
    end = time.monotonic()
    wall = end - wall0
    t = sim.time_us / 1e6
    print(
        f"vtol-sim: stopped at t = {t:.2f} s after {wall:.2f} s wall "
        f"({t / wall if wall > 0 else 0:.1f} sim s per wall s "
        f"incl. waiting for the autopilot), resends {sim.resends}, stale replies {sim.stale}",
        flush=True,
    )
    ru = resource.getrusage(resource.RUSAGE_SELF)
    served = end - sim.first_frame_wall if sim.first_frame_wall is not None else None
    # One machine-readable line for vtol-bench: wall time from the first frame served to the end.
    print(
        "vtol-sim: summary "
        + json.dumps(
            {
                "sim_s": t,
                "ticks": sim.k,
                "wall_s": wall,
                "served_wall_s": served,
                "resends": sim.resends,
                "stale": sim.stale,
                "cpu_s": ru.ru_utime + ru.ru_stime,
            }
        ),
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
