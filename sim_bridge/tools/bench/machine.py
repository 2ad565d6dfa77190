"""What the machine itself gives a benchmark: per-CPU load, process CPU time, vCPU stalls, steal time and the
lateness of an empty fixed-rate loop (the floor under the autopilot's realtime figures)."""

from __future__ import annotations

import gc
import json
import os
import time
from pathlib import Path

CLK_TCK = os.sysconf("SC_CLK_TCK")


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


def baseline_loop(rate_hz: float, duration_s: float) -> None:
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
