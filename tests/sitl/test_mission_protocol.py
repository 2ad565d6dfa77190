"""The mission protocol against a real autopilot, through the fault proxy (10 % of datagrams lost and 10 % swapped
with the next one, both ways): upload, download equal to the upload, clear; a SIGKILL mid-upload keeps the old
mission, and a completed upload survives a restart (missions.json in the instance's state dir).

The ground-station side is written here with pymavlink, as the spec's GCS behaves (mavlink.io/en/services/
mission.html): answer each request with its item; send COUNT again if no request comes; send the last item again if
no ACK comes; ask again for what does not come on a download. Waits are on the wall clock, as the protocol's timers.
"""

import json
import struct
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from gcs_scripts import tlogframes
from gcs_scripts.client import VehicleClient
from sim_bridge.sitl.pytest_plugin import SitlVehicle, claim_instance
from sim_bridge.tools.fault_proxy import FaultProxy, Faults

from .test_faults import free_udp_port

pytestmark = pytest.mark.sitl

REL, AMSL, MISSION = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_MISSION
HOME = (0, AMSL, M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 473977420, 85455940, 500.0)
# (seq, frame, command, param1, param2, x, y, z): every item kind the vehicle flies, each frame it takes.
PLAN = [
    HOME,
    (1, REL, M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0, 0, 10.0),
    (2, REL, M.MAV_CMD_NAV_WAYPOINT, 3.0, 0.0, 473977500, 85455900, 15.0),
    (3, REL, M.MAV_CMD_NAV_LOITER_TIME, 5.0, 0.0, 0, 0, 15.0),
    (4, MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 2.0, 1.5, 0, 0, 0.0),
    (5, REL, M.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT, 0.0, 0.0, 0, 0, 8.0),
    (6, MISSION, M.MAV_CMD_CONDITION_DELAY, 2.0, 0.0, 0, 0, 0.0),
    (7, MISSION, M.MAV_CMD_DO_JUMP, 5.0, 1.0, 0, 0, 0.0),
    (8, AMSL, M.MAV_CMD_NAV_LOITER_TO_ALT, 0.0, 0.0, 0, 0, 500.0),
    (9, REL, M.MAV_CMD_NAV_WAYPOINT, 2.0, 0.0, 0, 0, 8.0),
    (10, REL, M.MAV_CMD_NAV_LAND, 0.0, 0.0, 0, 0, 0.0),
]
SHORT = [HOME, (1, REL, M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0, 0, 4.0), (2, REL, M.MAV_CMD_NAV_LAND, 0.0, 0.0, 0, 0, 0.0)]
WALL_S = 60.0  # one whole transfer over the lossy link
ASK_S = 0.5  # a download's request unanswered this long is sent again (QGroundControl waits longer)


@pytest.fixture(scope="module")
def lossy(tmp_path_factory):
    """(vehicle, client, proxy): one vehicle whose ground station link goes through the fault proxy."""
    client_port = free_udp_port()
    proxy = FaultProxy(
        ("127.0.0.1", 0), ("127.0.0.1", client_port), Faults(drop_pct=10, reorder_pct=10), seed=13
    ).start()
    instance, lock = claim_instance()
    v = SitlVehicle(
        instance,
        lock,
        tmp_path_factory.mktemp(f"missions-{instance}"),
        connect=False,
        speed=2.0,
        autopilot_args=["--gcs", f"udpout:127.0.0.1:{proxy.listen_addr[1]}"],
    )
    c = VehicleClient(f"udpin:127.0.0.1:{client_port}", timeout_s=20.0).connect()
    try:
        yield v, c, proxy
    finally:
        c.close()
        v.close()
        proxy.stop()


class Transfer:
    """What one transfer took: requests the vehicle sent again, our own resends."""

    def __init__(self):
        self.rerequests = 0
        self.resends = 0


def for_us(msg):
    return getattr(msg, "target_system", 255) == 255


def upload(c, items, stop_after=None):
    """Upload ``items``; the final ACK's type and its opaque_id (read from the raw payload: the dialect lacks it).
    ``stop_after``: return once item ``stop_after`` has been sent (an upload left half done)."""
    mav, n, t = c.conn.mav, len(items), Transfer()
    mav.mission_count_send(c.sysid, 1, n, 0)
    asked: set[int] = set()
    last_tx, end = time.monotonic(), time.monotonic() + WALL_S
    while time.monotonic() < end:
        msg = c.recv(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), timeout_s=0.2)
        now = time.monotonic()
        if msg is None or not for_us(msg):
            if now - last_tx > 2.5:  # nothing for a while: our COUNT (before any request) or last item was lost
                t.resends += 1
                if not asked:
                    mav.mission_count_send(c.sysid, 1, n, 0)
                else:
                    mav.send(item_msg(mav, c.sysid, items[max(asked)]))
                last_tx = now
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type != M.MAV_MISSION_ACCEPTED or (asked and max(asked) == n - 1):
                buf = msg.get_msgbuf()
                body = bytes(buf[10 : 10 + buf[1]]) + bytes(8)
                return msg.type, struct.unpack_from("<I", body, 4)[0], t
            continue  # a late ACK of an earlier transfer
        assert msg.get_type() == "MISSION_REQUEST_INT", "a MISSION_ITEM_INT sender is asked with REQUEST_INT"
        t.rerequests += msg.seq in asked
        asked.add(msg.seq)
        mav.send(item_msg(mav, c.sysid, items[msg.seq]))
        last_tx = now
        if stop_after is not None and msg.seq == stop_after:
            return None, 0, t
    raise AssertionError(f"upload not acknowledged within {WALL_S} s (asked {sorted(asked)})")


def item_msg(mav, sysid, it):
    seq, frame, cmd, p1, p2, x, y, z = it
    return mav.mission_item_int_encode(sysid, 1, seq, frame, cmd, 0, 1, p1, p2, 0.0, 0.0, x, y, z, 0)


def ask(c, send, kinds, match, t=None):
    """Send ``send()`` every ``ASK_S`` until a message of ``kinds`` for which ``match`` holds comes."""
    end = time.monotonic() + WALL_S
    while time.monotonic() < end:
        send()
        t1 = time.monotonic() + ASK_S
        while time.monotonic() < t1:
            msg = c.recv(kinds, timeout_s=0.2)
            if msg is not None and for_us(msg) and match(msg):
                return msg
        if t is not None:
            t.resends += 1
    raise AssertionError(f"no {kinds} within {WALL_S} s")


def download(c):
    """(count, opaque_id, items 0..n-1 as field tuples, Transfer)."""
    mav, t = c.conn.mav, Transfer()
    count = ask(c, lambda: mav.mission_request_list_send(c.sysid, 1, 0), ("MISSION_COUNT",), lambda m: True, t)
    buf = count.get_msgbuf()
    opaque = struct.unpack_from("<I", bytes(buf[10 : 10 + buf[1]]) + bytes(9), 5)[0]
    items = []
    for seq in range(count.count):
        it = ask(
            c,
            lambda seq=seq: mav.mission_request_int_send(c.sysid, 1, seq, 0),
            ("MISSION_ITEM_INT",),
            lambda m, seq=seq: m.seq == seq,
            t,
        )
        items.append((it.seq, it.frame, it.command, it.param1, it.param2, it.x, it.y, it.z))
    mav.mission_ack_send(c.sysid, 1, M.MAV_MISSION_ACCEPTED, 0)
    return count.count, opaque, items, t


def clear(c):
    mav = c.conn.mav
    ack = ask(c, lambda: mav.mission_clear_all_send(c.sysid, 1, 0), ("MISSION_ACK",), lambda m: True)
    return ack.type


def start_autopilot(v, c):
    """Start the stopped autopilot again and wait for its heartbeat on the same link."""
    n = c.counts.get("HEARTBEAT", 0)
    v.start_autopilot()
    assert c.expect("HEARTBEAT", n, wall_s=20.0) is not None, v.proc.tail("autopilot", 15)


def restart_autopilot(v, c):
    """SIGKILL the autopilot, start it again, wait for its heartbeat on the same link."""
    v.stop_autopilot(kill=True)
    start_autopilot(v, c)
    c.catch_up()


def test_upload_download_clear_over_a_lossy_link(lossy):
    v, c, proxy = lossy
    result, opaque, up = upload(c, PLAN)
    assert result == M.MAV_MISSION_ACCEPTED and opaque != 0
    count, listed_id, items, down = download(c)
    assert count == len(PLAN) and listed_id == opaque
    assert items[1:] == PLAN[1:]
    assert items[0][1:3] == (M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT)  # item 0: the vehicle's home
    stats = proxy.stats()
    assert stats["a_to_b"]["dropped"] > 0 and stats["a_to_b"]["reordered"] > 0  # the vehicle's side
    assert stats["b_to_a"]["dropped"] > 0  # ours (COUNT, items, requests, heartbeats)
    assert up.rerequests + up.resends + down.resends > 0, "the faults never touched the transfer"
    print(
        f"\nmission over 10 % loss: upload re-requests {up.rerequests}, our resends {up.resends}; "
        f"download resends {down.resends}; proxy {stats}"
    )
    assert clear(c) == M.MAV_MISSION_ACCEPTED
    assert download(c)[:3] == (0, 0, [])


def test_sigkill_mid_upload_keeps_the_old_mission_and_a_completed_upload_survives_a_restart(lossy):
    v, c, _ = lossy
    result, old_id, _ = upload(c, PLAN)
    assert result == M.MAV_MISSION_ACCEPTED
    stored = json.loads((v.proc.state_dir / "missions.json").read_text())
    assert len(stored["items"]) == len(PLAN)
    upload(c, SHORT + PLAN[3:], stop_after=3)  # half of a new mission sent
    restart_autopilot(v, c)
    count, listed_id, items, _ = download(c)
    assert (count, listed_id) == (len(PLAN), old_id) and items[1:] == PLAN[1:]
    result, new_id, _ = upload(c, SHORT)
    assert result == M.MAV_MISSION_ACCEPTED and new_id != old_id
    restart_autopilot(v, c)  # at once after the ACK
    count, listed_id, items, _ = download(c)
    assert (count, listed_id) == (len(SHORT), new_id) and items[1:] == SHORT[1:]
    assert [p.name for p in v.proc.state_dir.iterdir() if p.name.startswith("missions")] == ["missions.json"]


def tlog_events(path):
    """(timestamp µs, type, seq) of each MISSION_ITEM_REACHED and MISSION_CURRENT the autopilot logged."""
    out = []
    for m in tlogframes.messages(path, ["MISSION_ITEM_REACHED", "MISSION_CURRENT"]):
        if m.get_srcSystem() != 255:
            out.append((round(m._timestamp * 1e6), m.get_type(), m.seq))
    return out


def test_the_stored_mission_flies_and_each_reached_item_is_logged_in_the_tick_the_next_one_starts(lossy):
    v, c, _ = lossy
    count, _id, items, _ = download(c)
    if (count, items[1:]) != (len(SHORT), SHORT[1:]):  # not left stored by the test before this one (run alone)
        assert upload(c, SHORT)[0] == M.MAV_MISSION_ACCEPTED
    c.wait_ready(vehicle_s=20.0)
    reached, flew = [], []
    c.listeners.append(lambda m: reached.append(m.seq) if m.get_type() == "MISSION_ITEM_REACHED" else None)
    # The truth above 0.5 m at any time since the start: over the lossy link a lost ACK is asked for again after a
    # wall-clock wait, in which the vehicle can fly the whole short mission (seen once in CI under load).
    c.listeners.append(lambda m: flew.append(m.alt) if m.get_type() == "SIM_STATE" and m.alt > 0.5 else None)
    c.arm()
    assert c.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    c.wait(lambda s: bool(flew), 20.0, "in the air")
    c.wait_landed(vehicle_s=60.0)
    # Over the lossy link a REACHED may be lost (it is not sent again; both were, once, in a CI run under load):
    # what arrived is in order, and the tlog below has them all.
    assert set(reached) <= {1, 2} and reached == sorted(reached)
    v.stop_autopilot(kill=False)  # the tlog closed and complete
    events = tlog_events(v.tlogs()[-1])
    start_autopilot(v, c)  # back for the tests after this one
    at = {(kind, seq): t for t, kind, seq in reversed(events)}  # the first of each
    assert at[("MISSION_ITEM_REACHED", 1)] == at[("MISSION_CURRENT", 2)]  # the same tick
    assert [e[1:] for e in events if e[1] == "MISSION_ITEM_REACHED"] == [
        ("MISSION_ITEM_REACHED", 1),
        ("MISSION_ITEM_REACHED", 2),
    ]
