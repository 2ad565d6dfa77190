"""Issue 6: MAVLink 2 signing on the GCS links — unsigned refused, signed accepted, replays refused."""

import hashlib
import os
import socket
import stat
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from gcs_scripts.client import VehicleClient

pytestmark = pytest.mark.sitl

KEY = hashlib.sha256(b"vtol-sitl test passphrase").digest()


class RawTcp:
    """A GCS that sends exactly the bytes we choose (to replay a captured signed packet)."""

    def __init__(self, port, key=None):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)
        self.sock.settimeout(0.2)
        self.mav = M.MAVLink(None, srcSystem=254, srcComponent=190)
        self.mav.robust_parsing = True
        if key:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)

    def command(self, sysid, cmd, *p):
        buf = self.mav.command_long_encode(sysid, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p)))).pack(self.mav)
        self.sock.sendall(buf)
        return buf

    def acks(self, command, wall_s=1.5, drain=None):
        out, end = [], time.monotonic() + wall_s
        while time.monotonic() < end:
            if drain:
                drain()  # keep the observing client current while we wait on this raw link
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == "COMMAND_ACK" and m.command == command and m.target_system == 254:
                    out.append(m)
        return out

    def close(self):
        self.sock.close()


@pytest.fixture
def signed_vehicle(sitl_factory, tmp_path):
    key_file = tmp_path / "key"
    key_file.write_text(KEY.hex())
    os.chmod(key_file, 0o600)
    v = sitl_factory(autopilot_args=["--signing-key", str(key_file)], connect=False)
    c = VehicleClient(v.urls["tcp"], timeout_s=20.0).connect()  # heartbeats may come unsigned
    c.conn.setup_signing(KEY, sign_outgoing=True)
    yield v, c
    c.close()


def test_unsigned_refused_signed_accepted_replay_refused(signed_vehicle):
    v, c = signed_vehicle
    c.param_set("DISARM_DELAY", 0)  # no auto-disarm: the raw links below wait on wall time
    c.wait_ready()
    raw = RawTcp(v.proc.ports["tcp"])
    raw.command(v.sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert raw.acks(M.MAV_CMD_COMPONENT_ARM_DISARM, drain=c.pump) == []  # unsigned: dropped, not even an ACK
    raw.command(v.sysid, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
    assert raw.acks(M.MAV_CMD_NAV_TAKEOFF, drain=c.pump) == []
    c.wait(lambda s: not s.armed, vehicle_s=10.0, what="still disarmed", hold_s=2.0)
    raw.close()

    signed = RawTcp(v.proc.ports["tcp"], KEY)
    arm_bytes = signed.command(v.sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert [a.result for a in signed.acks(M.MAV_CMD_COMPONENT_ARM_DISARM, drain=c.pump)] == [0]
    signed.command(v.sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    assert [a.result for a in signed.acks(M.MAV_CMD_COMPONENT_ARM_DISARM, drain=c.pump)] == [0]
    c.wait(lambda s: "Disarming motors" in s.texts, vehicle_s=10.0, what="disarmed")
    signed.sock.sendall(arm_bytes)  # the captured, validly signed ARM again
    assert signed.acks(M.MAV_CMD_COMPONENT_ARM_DISARM, drain=c.pump) == []
    c.wait(lambda s: not s.armed, vehicle_s=10.0, what="replay refused", hold_s=2.0)
    assert c.state.texts.count("Arming motors") == 1
    signed.close()


def test_signed_pymavlink_client_flies_and_key_never_logged(signed_vehicle):
    v, c = signed_vehicle
    c.wait_ready()
    c.arm()
    c.takeoff(3.0)
    c.wait_altitude(3.0, 0.3, 1.0, vehicle_s=30.0)
    # SETUP_SIGNING is refused while armed.
    n = len(c.state.texts)
    c.conn.mav.setup_signing_send(v.sysid, 1, list(hashlib.sha256(b"other").digest()), 0)
    c.wait(lambda s: any("disarm first" in t for t in s.texts[n:]), 5.0, "refusal")
    c.land()
    c.wait_landed(vehicle_s=60.0)
    for tlog in v.tlogs():
        assert KEY not in tlog.read_bytes() and KEY.hex().encode() not in tlog.read_bytes()


def test_setup_signing_creates_0600_key_file(sitl_factory, tmp_path):
    key_file = tmp_path / "new" / "key"
    v = sitl_factory(autopilot_args=["--signing-key", str(key_file)])
    c = v.client
    assert not key_file.exists()
    c.conn.mav.setup_signing_send(v.sysid, 1, list(KEY), 0)
    n = len(c.state.texts)
    c.wait(lambda s: any("Signing enabled" in t for t in s.texts[n:]), 5.0, "signing enabled")
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    assert bytes.fromhex(key_file.read_text().strip()) == KEY
    # From now on unsigned commands are refused; signed ones work.
    from gcs_scripts.client import CommandError

    with pytest.raises(CommandError) as e:
        c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION, retries=1, ack_timeout_s=0.5)
    assert e.value.result is None
    c.conn.setup_signing(KEY, sign_outgoing=True)
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == 0


def test_protocol_version_is_signed_when_signing_is_on(signed_vehicle):
    """The hand-framed PROTOCOL_VERSION carries a valid signature too (a signing client drops unsigned ones)."""
    v, c = signed_vehicle
    raw = []
    c.listeners.append(lambda m: raw.append(bytes(m.get_msgbuf())) if m.get_type() == "UNKNOWN_300" else None)
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 300) == 0
    c.pump(0.5)
    assert raw, "no PROTOCOL_VERSION frame"
    buf = raw[0]
    assert buf[2] & 0x01  # incompat flag: signed
    body, sig = buf[:-6], buf[-6:]
    assert hashlib.sha256(KEY + body).digest()[:6] == sig
