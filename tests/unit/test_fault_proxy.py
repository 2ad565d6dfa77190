"""FaultProxy between two plain loopback UDP sockets (A and B).

Synchronisation never sleeps: the helpers receive with short socket timeouts inside loops with an
overall deadline, and know a batch is finished when the proxy's own counters say every datagram
sent has been received and is no longer pending, and the receiver holds every forwarded one.
Traffic goes in windows of 50 so the kernel socket buffers never drop anything behind our back,
which keeps the seeded fault pattern deterministic.
"""

from __future__ import annotations

import json
import os
import selectors
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sim_bridge.tools.fault_proxy import COUNTER_NAMES, FaultProxy, Faults
from sim_bridge.tools.fault_proxy.cli import main

pytestmark = pytest.mark.unit

LOOPBACK = "127.0.0.1"
REPO_ROOT = Path(__file__).resolve().parents[2]
RECV_POLL_S = 0.02
BATCH_DEADLINE_S = 5.0


def _udp_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((LOOPBACK, 0))
    sock.settimeout(RECV_POLL_S)
    return sock


@pytest.fixture
def peers():
    a, b = _udp_socket(), _udp_socket()
    yield a, b
    a.close()
    b.close()


@pytest.fixture
def make_proxy(peers):
    """Start proxies listening on a free port and targeting B; all stopped at teardown."""
    started: list[FaultProxy] = []

    def _make(faults: Faults = Faults(), seed: int = 0, **kwargs) -> FaultProxy:
        proxy = FaultProxy((LOOPBACK, 0), peers[1].getsockname(), faults, seed=seed, **kwargs).start()
        started.append(proxy)
        return proxy

    yield _make
    for proxy in started:
        proxy.stop()


def _payloads(n: int, tag: bytes = b"p") -> list[bytes]:
    return [tag + b"%06d" % i + b"-" * (i % 17) for i in range(n)]


def _relay(proxy, sender, receiver, payloads, direction, dest, window=50) -> list[bytes]:
    """Send ``payloads`` sender→dest in windows; return what the receiver got, in arrival order."""
    got: list[bytes] = []
    before = _settled_counters(proxy, direction)
    sent = before["received"]
    for start in range(0, len(payloads), window):
        for payload in payloads[start : start + window]:
            sender.sendto(payload, dest)
            sent += 1
        deadline_s = time.monotonic() + BATCH_DEADLINE_S
        while True:
            counters = proxy.stats()[direction]
            forwarded = counters["forwarded"] - before["forwarded"]
            if counters["received"] == sent and counters["pending"] == 0 and len(got) >= forwarded:
                break
            try:
                got.append(receiver.recv(65535))
            except TimeoutError:
                pass
            assert time.monotonic() < deadline_s, f"batch did not drain: {counters}, got {len(got)}"
    assert len(got) == forwarded  # nothing from nowhere
    return got


def _settled_counters(proxy, direction) -> dict:
    """Counters once nothing is in flight: a receiver may see a datagram a moment before the
    proxy books it as forwarded, and that moment is all this spins over."""
    deadline_s = time.monotonic() + BATCH_DEADLINE_S
    while (counters := proxy.stats()[direction])["pending"]:
        assert time.monotonic() < deadline_s, f"proxy never settled: {counters}"
    return counters


def a_to_b(proxy, peers, payloads, **kw) -> list[bytes]:
    a, b = peers
    return _relay(proxy, a, b, payloads, "a_to_b", proxy.listen_addr, **kw)


def b_to_a(proxy, peers, payloads, relay_addr, **kw) -> list[bytes]:
    a, b = peers
    return _relay(proxy, b, a, payloads, "b_to_a", relay_addr, **kw)


def _learn_relay_addr(proxy, peers) -> tuple[str, int]:
    """One clean A→B datagram teaches the proxy A's address and B the proxy's relay address."""
    a, b = peers
    a.sendto(b"hello", proxy.listen_addr)
    deadline_s = time.monotonic() + BATCH_DEADLINE_S
    while True:
        try:
            data, relay_addr = b.recvfrom(65535)
            assert data == b"hello"
            return relay_addr
        except TimeoutError:
            assert time.monotonic() < deadline_s, "no datagram through the proxy"


# ------------------------------------------------------------------------------------------ faults


def test_faults_validation():
    with pytest.raises(ValueError):
        Faults(drop_pct=101)
    with pytest.raises(ValueError):
        Faults(corrupt_pct=-1)
    with pytest.raises(ValueError):
        Faults(delay_ms=float("nan"))
    with pytest.raises(ValueError):
        Faults(direction="sideways")
    assert Faults(direction="a_to_b").applies_to("a_to_b")
    assert not Faults(direction="a_to_b").applies_to("b_to_a")


def test_transparent_both_ways(make_proxy, peers):
    proxy = make_proxy()
    relay_addr = _learn_relay_addr(proxy, peers)
    there = _payloads(300, b"ab")
    back = _payloads(300, b"ba")
    assert a_to_b(proxy, peers, there) == there
    assert b_to_a(proxy, peers, back, relay_addr) == back
    stats = proxy.stats()
    assert set(stats) == {"a_to_b", "b_to_a"}
    assert set(stats["a_to_b"]) == set(COUNTER_NAMES)
    assert stats["a_to_b"]["forwarded"] == 301 and stats["b_to_a"]["forwarded"] == 300
    for direction in stats.values():
        assert direction["dropped"] == direction["duplicated"] == direction["corrupted"] == 0


def test_drop_about_ten_percent_keeps_order(make_proxy, peers):
    proxy = make_proxy(Faults(drop_pct=10), seed=7)
    sent = _payloads(2000)
    got = a_to_b(proxy, peers, sent)
    counters = proxy.stats()["a_to_b"]
    assert 150 <= counters["dropped"] <= 250
    assert counters["dropped"] + counters["forwarded"] == 2000
    assert len(got) == 2000 - counters["dropped"]
    index = {p: i for i, p in enumerate(sent)}
    assert [index[p] for p in got] == sorted(index[p] for p in got)  # survivors in order, no strangers


def test_same_seed_same_pattern_other_seed_differs(peers):
    faults = Faults(drop_pct=20, duplicate_pct=20, corrupt_pct=20)
    sent = _payloads(400)

    def run(seed: int) -> list[bytes]:
        with FaultProxy((LOOPBACK, 0), peers[1].getsockname(), faults, seed=seed) as proxy:
            return a_to_b(proxy, peers, sent)

    first, second, other = run(11), run(11), run(12)
    assert first == second
    assert first != other


def test_duplicates_appear(make_proxy, peers):
    proxy = make_proxy(Faults(duplicate_pct=100))
    sent = _payloads(20)
    assert a_to_b(proxy, peers, sent) == [p for p in sent for _ in range(2)]
    assert proxy.stats()["a_to_b"]["duplicated"] == 20

    proxy.set_faults(Faults(duplicate_pct=30))
    sent = _payloads(500, b"q")
    got = a_to_b(proxy, peers, sent)
    extra = proxy.stats()["a_to_b"]["duplicated"] - 20
    assert 100 <= extra <= 200
    assert len(got) == 500 + extra
    assert sorted(set(got)) == sorted(sent)


def test_reorder_swaps_adjacent(make_proxy, peers):
    proxy = make_proxy(Faults(reorder_pct=100))
    sent = _payloads(10)
    got = a_to_b(proxy, peers, sent, window=10)
    assert got == [sent[i ^ 1] for i in range(10)]  # 1,0,3,2,...
    assert proxy.stats()["a_to_b"]["reordered"] == 5


def test_reorder_without_follower_is_released(make_proxy, peers):
    proxy = make_proxy(Faults(reorder_pct=100, reorder_timeout_ms=30))
    start_s = time.monotonic()
    assert a_to_b(proxy, peers, [b"lonely"]) == [b"lonely"]
    assert time.monotonic() - start_s >= 0.03
    assert proxy.stats()["a_to_b"]["reordered"] == 0


def test_corrupt_changes_bytes_keeps_length(make_proxy, peers):
    proxy = make_proxy(Faults(corrupt_pct=100), seed=5)
    sent = _payloads(50)
    got = a_to_b(proxy, peers, sent)
    assert len(got) == 50
    for original, corrupted in zip(sent, got):
        assert len(corrupted) == len(original)
        assert 1 <= sum(x != y for x, y in zip(original, corrupted)) <= 3
    assert proxy.stats()["a_to_b"]["corrupted"] == 50


def test_delay_is_a_lower_bound(make_proxy, peers):
    delay_s = 0.06
    proxy = make_proxy(Faults(delay_ms=delay_s * 1000, jitter_ms=20))
    relay_addr = _learn_relay_addr(proxy, peers)
    a, b = peers
    for sender, receiver, dest in ((a, b, proxy.listen_addr), (b, a, relay_addr)):
        sent_at_s = {}
        for i in range(5):
            payload = b"d%d" % i
            sent_at_s[payload] = time.monotonic()
            sender.sendto(payload, dest)
        deadline_s = time.monotonic() + BATCH_DEADLINE_S
        while sent_at_s:
            try:
                payload = receiver.recv(65535)
            except TimeoutError:
                assert time.monotonic() < deadline_s, f"still waiting for {sorted(sent_at_s)}"
                continue
            assert time.monotonic() - sent_at_s.pop(payload) >= delay_s


def test_direction_limits_faults(make_proxy, peers):
    proxy = make_proxy()
    relay_addr = _learn_relay_addr(proxy, peers)
    proxy.set_faults(Faults(drop_pct=100, direction="a_to_b"))
    assert a_to_b(proxy, peers, _payloads(20)) == []
    back = _payloads(20, b"b")
    assert b_to_a(proxy, peers, back, relay_addr) == back
    proxy.set_faults(Faults(drop_pct=100, direction="b_to_a"))
    assert b_to_a(proxy, peers, back, relay_addr) == []
    assert a_to_b(proxy, peers, _payloads(5)) == _payloads(5)


def test_set_faults_live(make_proxy, peers):
    proxy = make_proxy()
    sent = _payloads(20)
    assert a_to_b(proxy, peers, sent) == sent
    proxy.set_faults(Faults(drop_pct=100))
    assert a_to_b(proxy, peers, sent) == []
    assert proxy.stats()["a_to_b"]["dropped"] == 20
    proxy.set_faults(Faults())
    assert a_to_b(proxy, peers, sent) == sent
    assert proxy.stats()["a_to_b"]["forwarded"] == 40


def test_queue_cap_then_prompt_stop_releases_port(peers):
    a, b = peers
    proxy = FaultProxy((LOOPBACK, 0), b.getsockname(), Faults(delay_ms=60_000), max_queued=10).start()
    port = proxy.listen_addr[1]
    for payload in _payloads(30):
        a.sendto(payload, proxy.listen_addr)
    deadline_s = time.monotonic() + BATCH_DEADLINE_S
    while proxy.stats()["a_to_b"]["received"] < 30:
        with pytest.raises(TimeoutError):
            b.recv(65535)  # doubles as the wait: nothing may come out for a minute
        assert time.monotonic() < deadline_s
    counters = proxy.stats()["a_to_b"]
    assert counters["overflowed"] == 20 and counters["pending"] == 10 and counters["forwarded"] == 0

    proxy.stop(timeout_s=1.0)  # raises TimeoutError if the thread is still alive by then
    assert not proxy.is_running
    proxy.stop()  # idempotent
    rebound = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rebound.bind((LOOPBACK, port))
    rebound.close()


def test_context_manager_and_single_start(peers):
    with FaultProxy((LOOPBACK, 0), peers[1].getsockname(), Faults()) as proxy:
        assert proxy.is_running
        with pytest.raises(RuntimeError):
            proxy.start()
    assert not proxy.is_running
    with pytest.raises(RuntimeError):
        _ = FaultProxy((LOOPBACK, 0), peers[1].getsockname(), Faults()).listen_addr


# --------------------------------------------------------------------------------------------- CLI


@pytest.mark.parametrize(
    "argv",
    [
        ["--listen", "nonsense", "--target", "127.0.0.1:14550"],
        ["--listen", "127.0.0.1:99999", "--target", "127.0.0.1:14550"],
        ["--listen", "127.0.0.1:0"],
        ["--listen", "127.0.0.1:0", "--target", "127.0.0.1:0"],
        ["--listen", "127.0.0.1:0", "--target", "127.0.0.1:14550", "--drop", "150"],
        ["--listen", "127.0.0.1:0", "--target", "127.0.0.1:14550", "--dup", "lots"],
        ["--listen", "127.0.0.1:0", "--target", "127.0.0.1:14550", "--direction", "sideways"],
        ["--listen", "127.0.0.1:0", "--target", "127.0.0.1:14550", "--seed", "-1"],
        ["--listen", "127.0.0.1:0", "--target", "127.0.0.1:14550", "--bogus"],
    ],
)
def test_cli_bad_argument_exits_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("fault_proxy: error: ")


def test_cli_forwards_and_prints_counters_on_sigterm(peers):
    a, b = peers
    target = "{}:{}".format(*b.getsockname())
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sim_bridge.tools.fault_proxy",
            "--listen",
            "127.0.0.1:0",
            "--target",
            target,
            "--delay-ms",
            "5",
            "--seed",
            "3",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=REPO_ROOT,
        env=env,
        text=True,
    )
    try:
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            assert sel.select(timeout=15.0), "CLI proxy printed nothing"
        banner = proc.stdout.readline()
        assert banner.startswith("fault_proxy: listening 127.0.0.1:"), banner
        port = int(banner.split()[2].rsplit(":", 1)[1])
        a.sendto(b"via-cli", (LOOPBACK, port))
        deadline_s = time.monotonic() + BATCH_DEADLINE_S
        while True:
            try:
                assert b.recv(65535) == b"via-cli"
                break
            except TimeoutError:
                assert time.monotonic() < deadline_s, "nothing through the CLI proxy"
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    counters = json.loads(out.strip().splitlines()[-1])
    assert counters["a_to_b"]["forwarded"] == 1 and counters["a_to_b"]["received"] == 1
