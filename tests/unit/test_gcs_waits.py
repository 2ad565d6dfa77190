"""Issue 21, "waits that say so": every ``vtol-gcs`` command that needs a vehicle says on stderr, as it starts
waiting, what it waits for and where, and gives up at ``--timeout`` with its one-line error and exit code 3; run
in-process with nothing listening (a free loopback port)."""

from __future__ import annotations

import io
import math
import socket
import time

import pytest

from gcs_scripts import cli, cli_support

pytestmark = pytest.mark.unit

# Each command of vtol-gcs that talks to a vehicle, with the arguments it needs to get that far.
VEHICLE_COMMANDS = [
    ["takeoff", "--alt", "10"],
    ["land"],
    ["goto", "--alt", "3"],
    ["param", "get", "ALT_KP"],
    ["param", "list"],
    ["monitor", "--duration", "1"],
    ["mission", "download"],
    ["mission", "status"],
    ["inject", "baro", "off"],
]


@pytest.fixture(autouse=True)
def budget_from_now(monkeypatch):
    """--timeout counted from the command's start, not from this process's imports (the tools' rule for a program
    that has just started)."""
    monkeypatch.setattr(cli_support, "STARTED_MONOTONIC", -math.inf)


class StampedStream(io.StringIO):
    """stderr that remembers when each line was written (monotonic seconds)."""

    def __init__(self) -> None:
        super().__init__()
        self.stamps: list[tuple[float, str]] = []

    def write(self, text: str) -> int:
        self.stamps.append((time.monotonic(), text))
        return super().write(text)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(argv: list[str]) -> tuple[int, StampedStream, float, float]:
    """(exit code, stderr, wall s from the start to the first stderr line, wall s in all)."""
    args = cli_support.parse(cli.build_parser(), argv)
    err = StampedStream()
    start = time.monotonic()
    code = cli_support.execute(args._module.NAME, args, args._module.run, out=io.StringIO(), err=err)
    end = time.monotonic()
    assert err.stamps, "nothing on stderr"
    return code, err, err.stamps[0][0] - start, end - start


@pytest.mark.parametrize("command", VEHICLE_COMMANDS, ids=lambda c: " ".join(c))
def test_each_command_says_what_it_waits_for_and_where_then_gives_up_at_the_timeout(command):
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    code, err, _first_s, total_s = run([*command, "--url", url, "--timeout", "0.4", "--json"])
    name = command[0]
    lines = err.getvalue().splitlines()
    assert lines[0] == f"vtol-gcs {name}: waiting for a vehicle heartbeat on {url} (gives up at --timeout 0.4 s) ..."
    assert lines[-1] == f"vtol-gcs {name}: no vehicle heartbeat on {url} within --timeout 0.4 s (is vtol-sitl running?)"
    assert code == cli_support.EXIT_NO_VEHICLE == 3
    assert total_s < 0.4 + 1.0


def test_the_line_comes_within_a_second_not_at_the_timeout():
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    code, err, first_s, total_s = run(["takeoff", "--alt", "10", "--url", url, "--timeout", "2.5"])
    assert code == 3 and first_s < 1.0 and total_s >= 2.0, (first_s, total_s)
    assert err.getvalue().startswith("vtol-gcs takeoff: waiting for a vehicle heartbeat on " + url)


def test_a_bad_url_is_bad_usage_before_any_wait():
    code, err, _first_s, _total_s = run(["land", "--url", "serial0", "--timeout", "5"])
    assert code == cli_support.EXIT_USAGE and "waiting" not in err.getvalue()
