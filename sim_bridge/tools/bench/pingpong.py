"""``vtol-bench``: how fast the two-process SITL runs, and how well the realtime loop keeps time.

Measures, on this machine, with the real processes started as ``vtol-sitl`` starts them (sim_bridge.launcher's
:class:`Instance`):

* **lockstep_speedup**: sim seconds per wall second of a full lockstep flight (autopilot + sim over UDP
  MAVLink, the autopilot's default GCS endpoints with telemetry at default rates, a socket of the bench bound
  on UDP 14550+10·i draining it, tlog on), ``--script 'arm@2,takeoff:10@3,land@40'``, 60 s of sim time at
  100 Hz; the median of ``--runs`` runs. Wall time counts from the first frame the sim serves to its end.
  The pair runs as ``vtol-sitl --speed 0`` runs one instance: with two or more cores, the sim and the autopilot
  on a core each, busy-waiting for each other (``--spin-us``); on one core, pinned together.
* **ceiling_speedup**: in the same runs, a bare two-process UDP ping-pong of the same two messages (the sensor
  frame SIM_STATE + SCALED_PRESSURE in one datagram, answered by HIL_ACTUATOR_CONTROLS), packed and parsed by
  pymavlink on both sides, pinned (and busy-waiting) as the pair is: steps per second ÷ 100.
  ``lockstep_over_ceiling`` is the ratio. ``ceiling_fast_speedup``: the same ping-pong with the SITL's own
  framers (SimCodec / SimLink), its IPC floor.
* **one_core**: the same three figures with the pair pinned to one core and sleeping in poll() between
  datagrams (``vtol-sitl --no-spin``, and how every lockstep pair in the test suite runs).
  The pair goes to the least busy core (an instance number the launcher's rule pins there); the GCS sink reads
  in batches every 5 ms, off the pair's cores when there is a free one, so telemetry never has to wake it.
* **realtime**: 100 Hz and 400 Hz, ``--realtime`` for 20 s each: the autopilot's tick lateness p50 / p99 / max
  and missed ticks (its LoopStats, printed at exit), and the CPU % of one core of each process (the scheduler's
  run time from /proc/<pid>/schedstat over the measured window, after start-up).
* **realtime baseline**: beside each rate, an empty loop that sleeps to its deadlines the same way: the
  lateness and CPU the machine itself gives (a VM's timer wake-ups can be milliseconds late and cost CPU).
* **stalls**: a loop that never sleeps reads the clock for a few seconds on each CPU; every gap over 1 ms is
  time the CPU was taken away (on a VM, by the hypervisor, whether or not the kernel counts it as steal).
  Lateness p99 cannot beat it.
* **core_step_us**: the median cost of one ``FlightCore.step`` (estimator, controller, reference, modes),
  measured in-process during a closed-loop take-off.

``--quick`` shortens everything (for the test), ``--json`` prints one JSON object, ``--runs N`` sets the number
of lockstep runs. A benchmark shares the machine: the load average is reported with the numbers.
"""

from __future__ import annotations

import argparse
import functools
import gc
import json
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from .launcher import Instance, ports, spin_us_for
from .launcher import claim_instance as launcher_claim

SCRIPT = "arm@2,takeoff:10@3,land@40"
FIRST_BENCH_INSTANCE = 61
CLK_TCK = os.sysconf("SC_CLK_TCK")
LOOP_STATS_RE = re.compile(r"^vtol-autopilot: loop stats (\{.*\})\s*$", re.M)
SIM_SUMMARY_RE = re.compile(r"^vtol-sim: summary (\{.*\})\s*$", re.M)


class BenchError(RuntimeError):
    pass


# -- instances and processes ---------------------------------------------------------------------------
def cpu_busy(sample_s: float = 0.3) -> dict[int, float]:
    """Fraction of each CPU busy over ``sample_s`` (from /proc/stat), for the CPUs we may run on."""

    def read() -> dict[int, tuple[int, int]]:
        out = {}
        try:
            lines = Path("/proc/stat").read_text().splitlines()
        except OSError:
            return out
        for line in lines:
            name, *vals = line.split()
            if name.startswith("cpu") and name != "cpu":
                v = [int(x) for x in vals]
                out[int(name[3:])] = (sum(v), v[3] + (v[4] if len(v) > 4 else 0))  # total, idle + iowait
        return out

    a = read()
    time.sleep(sample_s)
    b = read()
    busy = {}
    for cpu in sorted(os.sched_getaffinity(0)):
        if cpu in a and cpu in b and b[cpu][0] > a[cpu][0]:
            busy[cpu] = 1.0 - (b[cpu][1] - a[cpu][1]) / (b[cpu][0] - a[cpu][0])
    return busy


def claim_instance(first: int = FIRST_BENCH_INSTANCE, last: int = 99, core: int | None = None):
    """The launcher's instance claim (shared locks with the pytest plugin), as a BenchError when none is free."""
    try:
        return launcher_claim(first, last, core)
    except RuntimeError as exc:
        raise BenchError(str(exc)) from None


def proc_cpu_s(pid: int) -> float | None:
    """CPU time of a live process, seconds (None once it is gone): the scheduler's own count in ns from
    /proc/<pid>/schedstat, else utime + stime (whole clock ticks) from /proc/<pid>/stat."""
    try:
        return int(Path(f"/proc/{pid}/schedstat").read_text().split()[0]) / 1e9
    except (OSError, ValueError, IndexError):
        pass
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # fields 14 and 15 of proc(5)


class Drain:
    """A UDP socket bound on the GCS port the autopilot sends to, emptied by a thread every few ms.

    Like a ground station's event loop it reads in batches: it does not sleep in recv(), so a datagram from the
    autopilot never has to wake it (a wake-up would land on the pinned pair's core). The thread keeps off the
    cores in ``avoid`` when there is another one."""

    PERIOD_S = 0.005

    def __init__(self, port: int, avoid: set[int] | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.packets = 0
        self.bytes = 0
        self.avoid = avoid or set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        others = set(os.sched_getaffinity(0)) - self.avoid
        if others:
            try:
                os.sched_setaffinity(0, others)  # pid 0 from a thread: this thread only (Linux)
            except OSError:
                pass
        while True:
            stop = self._stop.wait(self.PERIOD_S)
            while True:
                try:
                    data = self.sock.recv(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    return
                self.packets += 1
                self.bytes += len(data)
            if stop:
                return

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.sock.close()


def _wait_for(pred, timeout_s: float, what: str, inst: Instance | None = None) -> None:
    end = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > end:
            raise BenchError(f"timed out waiting for {what}")
        if inst is not None and inst.dead():
            dead = inst.dead()[0]
            raise BenchError(f"{dead} exited early (code {inst.procs[dead].returncode}):\n{inst.tail(dead)}")
        time.sleep(0.02)


def _json_line(regex: re.Pattern, path: Path, what: str) -> dict:
    m = None
    try:
        matches = list(regex.finditer(path.read_text(errors="replace")))
        m = matches[-1] if matches else None
    except OSError:
        pass
    if m is None:
        raise BenchError(f"no {what} line in {path}")
    return json.loads(m.group(1))


class _Run:
    """A claimed instance, a scratch folder and a GCS drain; cleaned up on exit."""

    def __init__(self, prefer_idle_core: bool = False, spin_us: int = 0) -> None:
        self.spin_us = spin_us
        core = None
        if prefer_idle_core:
            busy = cpu_busy()
            core = min(busy, key=busy.get) if busy else None
        try:
            self.index, self._lock = claim_instance(core=core)
        except BenchError:
            self.index, self._lock = claim_instance()
        self.root = Path(tempfile.mkdtemp(prefix=f"vtol-bench-{self.index}-"))
        self.inst: Instance | None = None
        self.drain: Drain | None = None

    @property
    def cores(self) -> dict[str, int]:
        """The cores the launcher pins this instance's sim and autopilot to in lockstep."""
        return Instance(self.index, self.root, self.root, spin_us=self.spin_us).cores()

    def __enter__(self) -> _Run:
        try:
            self.drain = Drain(ports(self.index)["qgc"], avoid=set(self.cores.values()))
        except BaseException:
            self.__exit__()
            raise
        return self

    def instance(self, **kw) -> Instance:
        self.inst = Instance(self.index, self.root / "logs", self.root / "state", **kw)
        return self.inst

    def __exit__(self, *_exc) -> None:
        if self.inst is not None:
            self.inst.stop()
        if self.drain is not None:
            self.drain.close()
        self._lock.close()
        shutil.rmtree(self.root, ignore_errors=True)


# -- lockstep --------------------------------------------------------------------------------------------
def _tlog_max_alt(log_dir: Path) -> float | None:
    """Highest estimated altitude in the run's tlog (LOCAL_POSITION_NED): proof that a flight happened."""
    from pymavlink import mavutil

    best = None
    for path in log_dir.glob("*.tlog"):
        conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
        try:
            while (m := conn.recv_match(type="LOCAL_POSITION_NED")) is not None:
                best = -m.z if best is None else max(best, -m.z)
        finally:
            conn.close()
    return best


def run_lockstep(duration_s: float, rate_hz: float = 100.0, spin_us: int = 0) -> dict:
    with _Run(prefer_idle_core=True, spin_us=spin_us) as run:
        inst = run.instance(
            speed=0.0,
            seed=1,
            rate_hz=rate_hz,
            pin=True,
            spin_us=spin_us,
            sim_args=["--duration", f"{duration_s:g}"],
            autopilot_args=["--script", SCRIPT],
        )
        inst.start()
        sim = inst.procs["sim"]
        _wait_for(lambda: sim.poll() is not None, max(300.0, 10.0 * duration_s), "the lockstep run to end")
        inst.stop()
        summary = _json_line(SIM_SUMMARY_RE, inst.logs["sim"], "sim summary")
        loop = _json_line(LOOP_STATS_RE, inst.logs["autopilot"], "autopilot loop stats")
        wall = summary["served_wall_s"]
        if not wall or summary["sim_s"] < duration_s - 1e-6:
            raise BenchError(f"lockstep run incomplete: {summary}")
        return {
            "speedup": summary["sim_s"] / wall,
            "sim_s": summary["sim_s"],
            "wall_s": wall,
            "cores": run.cores,
            "spinning": inst.spinning,
            "resends": summary["resends"],
            "stale": summary["stale"],
            "sim_cpu_s": summary["cpu_s"],
            "autopilot_work_p50_us": loop["work_p50_us"],
            "autopilot_ticks": loop["ticks"],
            "gcs_packets": run.drain.packets,
            "gcs_bytes": run.drain.bytes,
            "max_alt_m": _tlog_max_alt(inst.log_dir),
        }


# -- ping-pong ceiling -------------------------------------------------------------------------------------
def _waiter(sock: socket.socket, spin_us: int):
    """wait() for ``sock`` to be readable as a lockstep end waits: SpinWait, then poll() (10 s at most)."""
    import select

    from autopilot.core.spin import SpinWait

    poller = select.poll()
    poller.register(sock, select.POLLIN)
    spin, poll_now = SpinWait(spin_us * 1e-6, time.perf_counter), functools.partial(poller.poll, 0)

    def wait() -> None:
        if not (spin.wait(poll_now) or poller.poll(10_000)):
            raise TimeoutError("ping-pong: no datagram for 10 s")

    return wait


def _pingpong_sim(steps: int, warmup: int, fast: bool, spin_us: int = 0) -> None:
    """The sim's side: pack the sensor frame, send it, wait for and parse the reply (pymavlink, or the SITL's
    own hand framer with ``fast``)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from .mavcodec import SimCodec

    out, inp = mavlink.MAVLink(None, srcSystem=250, srcComponent=1), mavlink.MAVLink(None)
    inp.robust_parsing = True
    fast_codec = SimCodec()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(10.0)
    print(sock.getsockname()[1], flush=True)
    _, peer = sock.recvfrom(65535)  # the autopilot side's hello
    sock.setblocking(False)
    wait = _waiter(sock, spin_us)

    def recv() -> bytes:
        wait()
        return sock.recv(65535)

    t0 = 0.0
    for k in range(warmup + steps):
        if k == warmup:
            t0 = time.perf_counter()
        t_ms, alt, press = k * 10, 1.0 + k * 1e-4, 1013.0 - k * 1e-5
        if fast:
            sock.sendto(fast_codec.sensor_frame(t_ms, press, 15.0, alt, 0.1, 0.0), peer)
            while not any(kind == "actuator" and t == t_ms * 1000 for kind, t, _u in fast_codec.parse(recv())):
                pass
            continue
        st = out.sim_state_encode(
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            -9.81,
            0.0,
            0.0,
            0.0,
            47.397742,
            8.545594,
            alt,
            0.0,
            0.0,
            0.0,
            0.0,
            -0.1,
        )
        sp = out.scaled_pressure_encode(t_ms, press, 0.0, 1500)
        sock.sendto(st.pack(out) + sp.pack(out), peer)
        while True:
            msgs = inp.parse_buffer(recv()) or []
            if any(m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == t_ms * 1000 for m in msgs):
                break
    wall = time.perf_counter() - t0
    sock.sendto(b"", peer)  # tell the other side to stop
    print(json.dumps({"steps": steps, "wall_s": wall, "steps_per_s": steps / wall}), flush=True)


def _pingpong_autopilot(port: int, fast: bool, spin_us: int = 0) -> None:
    """The autopilot's side: parse the frame, pack and send HIL_ACTUATOR_CONTROLS (pymavlink, or with ``fast``
    the autopilot's own SimLink: ``read_frames`` and ``send_actuator``)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from autopilot.shell.simlink import SimLink

    out, inp = mavlink.MAVLink(None, srcSystem=1, srcComponent=1), mavlink.MAVLink(None)
    inp.robust_parsing = True
    link = SimLink("127.0.0.1", port, 1, period_us=10000)  # a non-blocking socket
    wait = _waiter(link.sock, spin_us)
    link.sock.sendto(b"hello", link.addr)
    while True:
        try:
            wait()
        except TimeoutError:
            return
        if fast:
            for f in link.read_frames():
                link.send_actuator(f.time_us, 0.9, True)
            continue
        try:
            data = link.sock.recv(65535)
        except BlockingIOError:
            continue
        if not data:
            return
        for m in inp.parse_buffer(data) or []:
            if m.get_type() == "SCALED_PRESSURE":
                controls = [0.9] + [0.0] * 15
                link.sock.sendto(
                    out.hil_actuator_controls_encode(m.time_boot_ms * 1000, controls, 0, 1).pack(out), link.addr
                )


def run_pingpong(steps: int, cores: dict[str, int], fast: bool = False, warmup: int = 500, spin_us: int = 0) -> dict:
    """Both sides as processes pinned to ``cores`` ({"sim": c, "autopilot": c}) and busy-waiting with ``spin_us``,
    as the launcher runs a lockstep pair."""
    cpus = sorted(os.sched_getaffinity(0))
    me = [sys.executable, "-m", "sim_bridge.bench"]
    flag = (["--pingpong-fast"] if fast else []) + ["--pingpong-spin-us", str(spin_us)]
    sim = subprocess.Popen(
        me + ["--pingpong-sim", str(steps), "--pingpong-warmup", str(warmup)] + flag,
        stdout=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    ap = None
    try:
        if len(cpus) > 1:
            os.sched_setaffinity(sim.pid, {cores["sim"]})
        port = int(sim.stdout.readline())
        ap = subprocess.Popen(me + ["--pingpong-autopilot", str(port)] + flag, stdin=subprocess.DEVNULL)
        if len(cpus) > 1:
            os.sched_setaffinity(ap.pid, {cores["autopilot"]})
        out, _ = sim.communicate(timeout=300)
        res = json.loads(out.strip().splitlines()[-1])
        return {"steps_per_s": res["steps_per_s"], "speedup": res["steps_per_s"] / 100.0}
    finally:
        for p in (sim, ap):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()


# -- realtime ---------------------------------------------------------------------------------------------
def _baseline_loop(rate_hz: float, duration_s: float) -> None:
    """An empty fixed-rate loop that sleeps to each deadline like the autopilot's: what the machine itself
    allows (its timer and scheduler), printed as one JSON line."""
    period = 1.0 / rate_hz
    late = []
    c0, t0 = time.process_time(), time.monotonic()
    k = 1
    while True:
        deadline = t0 + k * period
        wait = deadline - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        now = time.monotonic()
        late.append((now - deadline) * 1e6)
        k = int((now - t0) / period) + 1  # skip missed ticks, as the autopilot does
        if now - t0 >= duration_s:
            break
    cpu = (time.process_time() - c0) / (time.monotonic() - t0) * 100.0
    late.sort()
    print(
        json.dumps(
            {
                "lateness_p50_us": late[len(late) // 2],
                "lateness_p99_us": late[int(0.99 * (len(late) - 1))],
                "lateness_max_us": late[-1],
                "cpu_pct": cpu,
                "ticks": len(late),
            }
        ),
        flush=True,
    )


def stall_probe(duration_s: float) -> dict:
    """Busy-read the clock on each CPU in turn for ``duration_s``: every gap over 1 ms is time the CPU did not
    run this process although it never slept (on an idle VM: the hypervisor ran something else). No loop that
    keeps deadlines can do better than these gaps. Also the steal time the kernel counted meanwhile."""
    cpus = sorted(os.sched_getaffinity(0))
    steal0, start = _steal_s(), time.monotonic()
    per_cpu = {}
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for cpu in cpus:
            os.sched_setaffinity(0, {cpu})
            gaps = []
            last = t0 = time.monotonic()
            while last - t0 < duration_s:
                now = time.monotonic()
                if now - last > 0.001:
                    gaps.append(now - last)
                last = now
            span = last - t0
            per_cpu[str(cpu)] = {
                "stalls_over_1ms_per_s": len(gaps) / span,
                "stalled_pct": 100.0 * sum(gaps) / span,
                "longest_ms": 1e3 * max(gaps, default=0.0),
            }
    finally:
        os.sched_setaffinity(0, set(cpus))
        if gc_was:
            gc.enable()
    steal1, capacity = _steal_s(), (time.monotonic() - start) * len(cpus)  # CPU-seconds the machine had meanwhile
    return {
        "duration_s": duration_s,
        "cpus": per_cpu,
        "steal_pct": 100.0 * (steal1 - steal0) / capacity if None not in (steal0, steal1) else None,
    }


def _steal_s() -> float | None:
    """Steal time of all CPUs (seconds, /proc/stat): time the hypervisor ran something else on our vCPUs."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()
        return int(fields[8]) / CLK_TCK
    except (OSError, ValueError, IndexError):
        return None


def run_baseline(rate_hz: float, duration_s: float) -> dict:
    me = [
        sys.executable,
        "-m",
        "sim_bridge.bench",
        "--baseline-loop",
        f"{rate_hz:g}",
        "--realtime-s",
        f"{duration_s:g}",
    ]
    out = subprocess.run(me, capture_output=True, text=True, timeout=60.0 + 2 * duration_s, stdin=subprocess.DEVNULL)
    if out.returncode != 0:
        raise BenchError(f"baseline loop failed: {out.stderr[-500:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_realtime(rate_hz: float, duration_s: float) -> dict:
    settle_s = 0.5
    with _Run() as run:
        inst = run.instance(
            realtime=True, seed=1, rate_hz=rate_hz, autopilot_args=["--run-for", f"{duration_s + 2 * settle_s:g}"]
        )
        inst.start(("sim",))
        inst.start(("autopilot",))
        ap, sim = inst.procs["autopilot"], inst.procs["sim"]
        _wait_for(
            lambda: "vtol-autopilot: sysid" in inst.logs["autopilot"].read_text(errors="replace"),
            60.0,
            "the autopilot to start",
            inst,
        )
        time.sleep(settle_s)
        w0, a0, s0 = time.monotonic(), proc_cpu_s(ap.pid), proc_cpu_s(sim.pid)
        time.sleep(duration_s)
        w1, a1, s1 = time.monotonic(), proc_cpu_s(ap.pid), proc_cpu_s(sim.pid)
        _wait_for(lambda: ap.poll() is not None, 30.0 + duration_s, "the autopilot's --run-for to end")
        loop = _json_line(LOOP_STATS_RE, inst.logs["autopilot"], "autopilot loop stats")
        if None in (a0, a1, s0, s1):
            raise BenchError("a realtime process ended inside the measured window")
        wall = w1 - w0
        return {
            "rate_hz": rate_hz,
            "duration_s": wall,
            "ticks": loop["ticks"],
            "missed": loop["missed"],
            "overruns": loop["overruns"],
            "lateness_p50_us": loop["lateness_p50_us"],
            "lateness_p99_us": loop["lateness_p99_us"],
            "lateness_max_us": loop["lateness_max_us"],
            "work_p50_us": loop["work_p50_us"],
            "cpu_autopilot_pct": 100.0 * (a1 - a0) / wall,
            "cpu_sim_pct": 100.0 * (s1 - s0) / wall,
            "gcs_packets": run.drain.packets,
        }


# -- the core step in-process -----------------------------------------------------------------------------
def core_step(steps: int) -> dict:
    """``FlightCore.step`` timed per call: baro zeroing, arm, take-off to 10 m and climb."""
    from .closed_loop import ClosedLoop

    cl = ClosedLoop(seed=1, rate_hz=100.0)
    times: list[float] = []
    step = cl.core.step
    clock = time.perf_counter

    def timed(inp, dt):
        t0 = clock()
        out = step(inp, dt)
        times.append(clock() - t0)
        return out

    cl.core.step = timed
    cl.arm_and_takeoff(10.0)
    cl.run_for(max(0.0, steps - len(times)) * cl.dt_s)
    us = sorted(t * 1e6 for t in times)
    return {"median_us": statistics.median(us), "p99_us": us[int(0.99 * (len(us) - 1))], "steps": len(us)}


# -- the report -------------------------------------------------------------------------------------------
def measure(args: argparse.Namespace) -> dict:
    quick = args.quick
    runs = args.runs if args.runs is not None else (1 if quick else 3)
    lock_s = args.lockstep_s if args.lockstep_s is not None else (6.0 if quick else 60.0)
    rt_s = args.realtime_s if args.realtime_s is not None else (1.0 if quick else 20.0)
    pp_steps = 1000 if quick else 20000
    load0 = os.getloadavg()
    spin = spin_us_for(0.0, 1) if len(os.sched_getaffinity(0)) > 1 else 0  # as vtol-sitl --speed 0 runs one instance
    modes = {"default": spin, "one_core": 0} if spin else {"default": 0}
    res = {m: {"lock": [], "ceil": [], "fast": []} for m in modes}
    for _ in range(runs):  # each lockstep run next to its ceilings, on the same cores, so they see the same load
        for mode, spin_us in modes.items():
            r = res[mode]
            r["lock"].append(run_lockstep(lock_s, spin_us=spin_us))
            cores = r["lock"][-1]["cores"]
            r["ceil"].append(run_pingpong(pp_steps, cores, spin_us=spin_us))
            r["fast"].append(run_pingpong(pp_steps, cores, fast=True, spin_us=spin_us))

    def figures(r: dict) -> dict:
        lock_speed = statistics.median(x["speedup"] for x in r["lock"])
        ceil_speed = statistics.median(x["speedup"] for x in r["ceil"])
        return {
            "lockstep_speedup": lock_speed,
            "lockstep_runs": [x["speedup"] for x in r["lock"]],
            "ceiling_speedup": ceil_speed,
            "ceiling_steps_per_s": statistics.median(x["steps_per_s"] for x in r["ceil"]),
            "lockstep_over_ceiling": lock_speed / ceil_speed if ceil_speed > 0 else 0.0,
            "ceiling_fast_speedup": statistics.median(x["speedup"] for x in r["fast"]),
        }

    main_fig = figures(res["default"])
    lock = res["default"]["lock"]
    realtime = {f"{r:g}": run_realtime(r, rt_s) | {"baseline": run_baseline(r, rt_s)} for r in (100.0, 400.0)}
    stalls = stall_probe(0.5 if quick else 3.0)
    core = core_step(500 if quick else 5000)
    return {
        **main_fig,
        "lockstep": {"sim_s": lock_s, "rate_hz": 100.0, "script": SCRIPT, "spin_us": spin, "runs": lock},
        "one_core": figures(res["one_core"]) | {"runs": res["one_core"]["lock"]} if "one_core" in res else None,
        "realtime": realtime,
        "stalls": stalls,
        "core_step_us": core["median_us"],
        "core_step_p99_us": core["p99_us"],
        "cpus": len(os.sched_getaffinity(0)),
        "loadavg_start": list(load0),
        "loadavg_end": list(os.getloadavg()),
        "quick": quick,
    }


def table(r: dict) -> str:
    lines = [
        f"vtol-bench ({'quick, ' if r['quick'] else ''}{r['cpus']} CPUs, load "
        f"{r['loadavg_start'][0]:.2f} -> {r['loadavg_end'][0]:.2f})",
        "",
    ]
    lk = r["lockstep"]
    lines.append(f"lockstep 100 Hz, {lk['sim_s']:g} s sim, telemetry + tlog, script {lk['script']}")
    blocks = [(r, "sim and autopilot on a core each, busy-waiting" if lk["spin_us"] else "pair pinned to one core")]
    if r.get("one_core"):
        blocks.append((r["one_core"], "pair pinned to one core, sleeping in poll() (--no-spin)"))
    for fig, how in blocks:
        lines.append(f" {how}:")
        lines.append(
            f"  speedup (median)        {fig['lockstep_speedup']:8.1f} x   runs: "
            + ", ".join(f"{x:.1f}" for x in fig["lockstep_runs"])
        )
        run0 = (lk["runs"] if fig is r else fig["runs"])[0]
        lines.append(
            f"  autopilot work p50      {run0['autopilot_work_p50_us']:8.0f} us/frame, max alt "
            f"{run0['max_alt_m'] if run0['max_alt_m'] is not None else float('nan'):.2f} m, "
            f"resends {run0['resends']}, GCS packets {run0['gcs_packets']}"
        )
        lines.append(
            f"  ceiling (ping-pong)     {fig['ceiling_speedup']:8.1f} x   ({fig['ceiling_steps_per_s']:.0f} steps/s, "
            "pymavlink both sides)"
        )
        lines.append(
            f"  ping-pong, own framer   {fig['ceiling_fast_speedup']:8.1f} x   (SimCodec / SimLink, as the SITL runs)"
        )
        lines.append(f"  lockstep / ceiling      {fig['lockstep_over_ceiling']:8.2f}")
    lines.append("")
    lines.append(
        f"realtime {'rate':>6} {'p50 us':>8} {'p99 us':>8} {'max us':>8} {'missed':>7} {'ticks':>7} "
        f"{'AP cpu%':>8} {'sim cpu%':>9}"
    )
    for rt in r["realtime"].values():
        lines.append(
            f"         {rt['rate_hz']:>6g} {rt['lateness_p50_us']:>8.0f} {rt['lateness_p99_us']:>8.0f} "
            f"{rt['lateness_max_us']:>8.0f} {rt['missed']:>7} {rt['ticks']:>7} {rt['cpu_autopilot_pct']:>8.1f} "
            f"{rt['cpu_sim_pct']:>9.1f}"
        )
        b = rt["baseline"]
        lines.append(
            f"   empty  {rt['rate_hz']:>6g} {b['lateness_p50_us']:>8.0f} {b['lateness_p99_us']:>8.0f} "
            f"{b['lateness_max_us']:>8.0f} {'':>7} {b['ticks']:>7} {b['cpu_pct']:>8.1f}   (a sleeping loop "
            "with no work: the machine's own floor)"
        )
    st = r["stalls"]
    lines.append(
        f"vCPU stalls (a busy loop that never sleeps, {st['duration_s']:g} s per CPU; steal "
        + (f"{st['steal_pct']:.1f} %" if st["steal_pct"] is not None else "n/a")
        + "):"
    )
    for cpu, c in st["cpus"].items():
        lines.append(
            f"  cpu {cpu}: {c['stalls_over_1ms_per_s']:6.1f} gaps > 1 ms per s, {c['stalled_pct']:5.1f} % of the "
            f"time, longest {c['longest_ms']:.1f} ms"
        )
    lines.append("")
    lines.append(f"core step (in-process)  {r['core_step_us']:8.1f} us median, {r['core_step_p99_us']:.1f} us p99")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="vtol-bench", description="Benchmark the vtol-sitl lockstep speed and realtime loop."
    )
    ap.add_argument("--quick", action="store_true", help="short runs (6 s lockstep, 1 s realtime, one run)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ap.add_argument("--runs", type=int, default=None, help="lockstep runs, the median is reported (default 3, quick 1)")
    ap.add_argument("--lockstep-s", type=float, default=None, help="sim seconds per lockstep run (default 60)")
    ap.add_argument(
        "--realtime-s", type=float, default=None, help="measured wall seconds per realtime rate (default 20)"
    )
    ap.add_argument("--pingpong-sim", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--pingpong-warmup", type=int, default=500, help=argparse.SUPPRESS)
    ap.add_argument("--pingpong-autopilot", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--pingpong-fast", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--pingpong-spin-us", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--baseline-loop", type=float, default=None, help=argparse.SUPPRESS)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.pingpong_sim is not None:
        _pingpong_sim(args.pingpong_sim, args.pingpong_warmup, args.pingpong_fast, args.pingpong_spin_us)
        return 0
    if args.baseline_loop is not None:
        _baseline_loop(args.baseline_loop, args.realtime_s or 20.0)
        return 0
    if args.pingpong_autopilot is not None:
        _pingpong_autopilot(args.pingpong_autopilot, args.pingpong_fast, args.pingpong_spin_us)
        return 0
    if args.runs is not None and args.runs < 1:
        print("vtol-bench: --runs must be >= 1", file=sys.stderr)
        return 2
    try:
        result = measure(args)
    except BenchError as exc:
        print(f"vtol-bench: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(result) if args.json else table(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
