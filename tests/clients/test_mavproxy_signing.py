"""MAVProxy, unmodified and headless, flying a vehicle that requires MAVLink 2 signing.

The autopilot reads a passphrase from its ``--signing-key`` file and, like MAVProxy's ``signing key
PASSPHRASE``, takes its SHA-256 as the key. Until MAVProxy has that key its commands are dropped (unsigned,
then signed with a wrong key): ``arm throttle`` leaves the vehicle disarmed and gets no COMMAND_ACK. With
the key, MAVProxy arms, takes off, lands. A pymavlink client on the TCP port, signing with the same key,
watches the vehicle on its own clock.
"""

from __future__ import annotations

import hashlib
import os
import time

import pytest

from autopilot.wire.signing import key_from_bytes
from gcs_scripts.client import VehicleClient, mavlink

from .helpers import CLIENT_SPEED, before_cleanup
from .test_mavproxy import expect_detected, land_with_mavproxy, start_mavproxy

pytestmark = pytest.mark.clients

SPEED = CLIENT_SPEED
PASSPHRASE = "vtol-sitl-mavproxy-signing"  # no spaces (one console argument), neither 32 bytes nor 64 hex chars
WRONG_PASSPHRASE = "not-the-vehicle-passphrase"
ALT_M, TOL_M, HOLD_S = 5.0, 0.3, 5.0
REFUSED_HOLD_S = 4.0  # vehicle seconds the vehicle must stay disarmed after a refused 'arm throttle'


def mavproxy_key(passphrase: str) -> bytes:
    """MAVProxy's own derivation (mavproxy_signing.SigningModule.passphrase_to_key, which does not use self)."""
    from MAVProxy.modules.mavproxy_signing import SigningModule

    return SigningModule.passphrase_to_key(None, passphrase)


class ArmWatch:
    """Every armed HEARTBEAT and every 'Arming' text the pymavlink client sees, from the moment it is attached."""

    def __init__(self, client: VehicleClient) -> None:
        self.armed_at: list[float] = []
        self.texts: list[str] = []
        self.client = client
        client.listeners.append(self)

    def __call__(self, msg) -> None:
        t = msg.get_type()
        if (
            t == "HEARTBEAT"
            and msg.get_srcSystem() == self.client.sysid
            and msg.get_srcComponent() == self.client.compid
            and msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        ):
            self.armed_at.append(self.client.state.time_s)
        elif t == "STATUSTEXT" and "arm" in msg.text.lower():
            self.texts.append(msg.text)

    def close(self) -> None:
        self.client.listeners.remove(self)


def assert_arm_refused(mp, tcp: VehicleClient, why: str) -> None:
    """'arm throttle' through MAVProxy: no ACK, and the vehicle stays disarmed for REFUSED_HOLD_S vehicle seconds."""
    watch = ArmWatch(tcp)
    try:
        mark = mp.send("arm throttle")
        held = tcp.wait(
            lambda s: not s.armed,
            vehicle_s=REFUSED_HOLD_S + 4.0,
            what=f"disarmed ({why})",
            hold_s=REFUSED_HOLD_S,
            wall_s=30.0,
        )
    finally:
        watch.close()
    assert not held.armed
    assert watch.armed_at == [], f"{why}: the vehicle armed at vehicle time {watch.armed_at[0]:.2f} s"
    assert watch.texts == [], f"{why}: the vehicle reported {watch.texts}"
    answers = [line for line in mp.lines[mark:] if "COMPONENT_ARM_DISARM" in line or "ARMED" in line]
    assert answers == [], f"{why}: MAVProxy got an answer to 'arm throttle': {answers}"


def test_mavproxy_signing_key_flight(sitl_factory, tmp_path):
    key = hashlib.sha256(PASSPHRASE.encode("ascii")).digest()
    key_file = tmp_path / "signing.key"
    key_file.write_text(PASSPHRASE + "\n")
    os.chmod(key_file, 0o600)
    # Both ends derive the same key from the passphrase (the autopilot's file parser, MAVProxy's command).
    assert key_from_bytes(key_file.read_bytes()) == key
    assert mavproxy_key(PASSPHRASE) == key
    assert mavproxy_key(WRONG_PASSPHRASE) != key

    vehicle = sitl_factory(speed=SPEED, connect=False, autopilot_args=["--signing-key", str(key_file)])
    mp = start_mavproxy(vehicle, tmp_path)
    tcp = None
    t0 = time.monotonic()
    try:
        # The vehicle signs what it sends; MAVProxy without a key accepts signed frames unchecked.
        expect_detected(mp, vehicle)

        tcp = VehicleClient(vehicle.urls["tcp"], timeout_s=30.0).connect()  # heartbeats may come unsigned
        tcp.conn.setup_signing(key, sign_outgoing=True)
        assert tcp.param_get("DISARM_DELAY") == pytest.approx(10.0)  # a signed round trip works
        tcp.wait_ready(vehicle_s=30.0)

        # 1. MAVProxy without a key: its unsigned COMMAND_LONG is dropped.
        assert_arm_refused(mp, tcp, "MAVProxy unsigned")

        # 2. MAVProxy with a wrong key: signed, but the signature does not verify.
        mark = mp.send(f"signing key {WRONG_PASSPHRASE}")
        mp.expect(r"Setup signing key", 20, mark, what="wrong key set")
        assert_arm_refused(mp, tcp, "MAVProxy signing with a wrong key")

        # 3. The right key: MAVProxy arms, takes off, holds, lands.
        key_mark = mp.send(f"signing key {PASSPHRASE}")
        mp.expect(r"Setup signing key", 20, key_mark, what="key set")
        # MAVProxy's parameter requests were dropped too until now: no download before the key.
        assert not any(line.startswith("Received ") and "parameters" in line for line in mp.lines[:key_mark]), (
            "MAVProxy downloaded parameters with unsigned / wrongly signed requests"
        )

        mark = mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", 20, mark)
        mp.expect(r"(?<!DIS)ARMED\b", 20, mark, what="ARMED")
        tcp.wait(lambda s: s.armed, vehicle_s=5.0, what="armed (seen by the signed pymavlink client)")

        mark = mp.send(f"takeoff {ALT_M:g}")  # well within DISARM_DELAY (10 s vehicle, 5 s wall)
        mp.expect(r"NAV_TAKEOFF: ACCEPTED", 20, mark)
        held = tcp.wait_altitude(ALT_M, TOL_M, HOLD_S, vehicle_s=40.0)
        assert abs(held.alt_m - ALT_M) <= TOL_M and held.armed

        # MAVProxy, now verifying signatures, still receives the vehicle's telemetry.
        mark = mp.send("status GLOBAL_POSITION_INT")
        m = mp.expect(r"GLOBAL_POSITION_INT \{time_boot_ms : (\d+),.*relative_alt : (-?\d+)", 20, mark)
        assert abs(int(m[2]) / 1000.0 - ALT_M) <= TOL_M, m[0]
        assert int(m[1]) / 1000.0 >= held.time_s - 5.0, "MAVProxy's GLOBAL_POSITION_INT is stale"

        n_params = int(mp.expect(r"Received (\d+) parameters", 30, key_mark, what="parameter download")[1])
        assert n_params == len(tcp.param_list())

        land_with_mavproxy(mp, tcp)
    finally:
        code = mp.close()
        if tcp is not None:
            tcp.close()
    out = mp.output()
    print(f"\nMAVProxy signed flight: wall {time.monotonic() - t0:.1f} s at lockstep speed {SPEED:g}, exit code {code}")
    assert "Traceback" not in before_cleanup(out), "MAVProxy raised an exception:\n" + mp.tail()
    assert code is not None and code >= 0 and "Unloading module link" in out, (
        f"MAVProxy did not shut down by itself at the end of its input (exit code {code})"
    )
    for tlog in vehicle.tlogs():  # the key is in neither the vehicle's log nor MAVProxy's
        data = tlog.read_bytes()
        assert key not in data and key.hex().encode() not in data and PASSPHRASE.encode() not in data
    mp_tlog = (tmp_path / "mavproxy" / "mav.tlog").read_bytes()
    assert key not in mp_tlog and PASSPHRASE.encode() not in mp_tlog
