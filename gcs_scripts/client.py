"""A small ground-station client over pymavlink: connect, follow the vehicle's state, command, wait.

Waits run on the *vehicle's* clock (``time_boot_ms`` of its messages), with a wall-clock timeout as well, so
they are right at any lockstep speed and never hang: "held within ±tol for N s of vehicle time", as
ArduPilot's autotest does. Commands follow the MAVLink command protocol: resent on a missing ACK, and a
non-accepted result raises :class:`CommandError` carrying the vehicle's STATUSTEXT reason.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

MODES = {"ALT_HOLD": 2, "GUIDED": 4, "LAND": 9}
MODE_NAMES = {v: k for k, v in MODES.items()}
LANDED = {
    mavlink.MAV_LANDED_STATE_ON_GROUND: "ON_GROUND",
    mavlink.MAV_LANDED_STATE_IN_AIR: "IN_AIR",
    mavlink.MAV_LANDED_STATE_TAKEOFF: "TAKEOFF",
    mavlink.MAV_LANDED_STATE_LANDING: "LANDING",
    mavlink.MAV_LANDED_STATE_UNDEFINED: "UNDEFINED",
}
RESULTS = {v.name.replace("MAV_RESULT_", ""): k for k, v in mavlink.enums["MAV_RESULT"].items()}
RESULT_NAMES = {k: v for v, k in RESULTS.items()}


class VehicleError(RuntimeError):
    """Base of the client's errors."""


class NoVehicle(VehicleError):
    """No heartbeat from a vehicle within the timeout."""


class WaitTimeout(VehicleError, TimeoutError):
    """A wait did not complete in vehicle time or wall time."""


class CommandError(VehicleError):
    def __init__(self, command: int, result: int | None, reason: str = "") -> None:
        self.command, self.result, self.reason = command, result, reason
        what = "no COMMAND_ACK" if result is None else RESULT_NAMES.get(result, str(result))
        super().__init__(f"command {command}: {what}" + (f" ({reason})" if reason else ""))


@dataclass
class VehicleState:
    """What the client knows of the vehicle, updated from every message received."""

    time_s: float = math.nan  # vehicle time (time_boot_ms)
    alt_m: float = math.nan  # relative altitude (GLOBAL_POSITION_INT)
    climb_mps: float = math.nan
    true_alt_m: float = math.nan  # SIM_STATE (SITL truth)
    true_climb_mps: float = math.nan
    armed: bool = False
    mode: str = "?"
    custom_mode: int = -1
    system_status: int = 0
    landed: str = "UNDEFINED"
    thrust_pct: float = math.nan
    est_ratio: float = math.nan
    texts: list = field(default_factory=list)


class VehicleClient:
    def __init__(
        self,
        url: str,
        timeout_s: float = 10.0,
        source_system: int = 255,
        source_component: int = 190,
        heartbeat: bool = True,
    ) -> None:
        self.url = url
        self.timeout_s = timeout_s
        self.state = VehicleState()
        self.sysid: int | None = None
        self.compid = mavlink.MAV_COMP_ID_AUTOPILOT1
        self._send_hb = heartbeat
        self._hb_wall = 0.0
        self.conn = self._open(url, source_system, source_component)
        self.listeners: list[Callable] = []
        self.params: dict[str, float] = {}
        self.latest: dict[str, object] = {}  # the last message of each type
        self.counts: dict[str, int] = {}  # how many of each type have arrived
        # Optional: called while receiving; a non-empty string ends the current wait or command with a VehicleError
        # (e.g. "the vehicle process exited"), so a caller that knows the vehicle is gone need not sit out a timeout.
        self.watchdog: Callable[[], str | None] | None = None
        self._timesync: bool | None = None  # whether the vehicle answers TIMESYNC (catch_up's marker); None: not known
        self._sync_token = time.monotonic_ns() & 0xFFFFFFFFFFFF

    def _open(self, url: str, source_system: int, source_component: int):
        """The pymavlink connection; a TCP server still starting is retried until the timeout."""
        end = time.monotonic() + self.timeout_s
        while True:
            try:
                return mavutil.mavlink_connection(
                    url,
                    source_system=source_system,
                    source_component=source_component,
                    dialect="ardupilotmega",
                    autoreconnect=True,
                    retries=0,
                )
            except (ConnectionRefusedError, ConnectionResetError) as exc:
                if time.monotonic() >= end:
                    raise NoVehicle(f"cannot connect to {url}: {exc.strerror} (is vtol-sitl running?)") from None
                time.sleep(0.1)  # a retry interval for a refused connect, not a synchronisation
            except OSError as exc:
                raise NoVehicle(f"cannot open {url}: {exc.strerror or exc}") from None

    # -- receiving -----------------------------------------------------------------------------------
    def _heartbeat(self) -> None:
        now = time.monotonic()
        if self._send_hb and now - self._hb_wall >= 1.0:
            self._hb_wall = now
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def connect(self) -> VehicleClient:
        """Wait for the autopilot's HEARTBEAT (raises :class:`NoVehicle`)."""
        end = time.monotonic() + self.timeout_s
        while time.monotonic() < end:
            self._heartbeat()
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcComponent() == self.compid and msg.type != mavlink.MAV_TYPE_GCS:
                self.sysid = msg.get_srcSystem()
                self.conn.target_system, self.conn.target_component = self.sysid, self.compid
                self._update(msg)
                self._hb_wall = 0.0
                self._heartbeat()  # now that the link has a peer: the vehicle hears a GCS at once
                return self
        raise NoVehicle(f"no vehicle heartbeat on {self.url} within {self.timeout_s:g} s (is vtol-sitl running?)")

    def _update(self, msg) -> None:
        s = self.state
        t = msg.get_type()
        if t.startswith("UNKNOWN_"):
            # pymavlink keeps messages missing from its dialect (e.g. PROTOCOL_VERSION) raw, without a header.
            for fn in self.listeners:
                fn(msg)
            return
        if self.sysid is not None and msg.get_srcSystem() != self.sysid:
            return
        self.latest[t] = msg
        self.counts[t] = self.counts.get(t, 0) + 1
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None and t != "SCALED_PRESSURE":
            s.time_s = tb / 1000.0
        if t == "HEARTBEAT" and msg.get_srcComponent() == self.compid:
            s.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            s.custom_mode = msg.custom_mode
            s.mode = MODE_NAMES.get(msg.custom_mode, str(msg.custom_mode))
            s.system_status = msg.system_status
        elif t == "GLOBAL_POSITION_INT":
            s.alt_m = msg.relative_alt / 1000.0
            s.climb_mps = -msg.vz / 100.0
        elif t == "EXTENDED_SYS_STATE":
            s.landed = LANDED.get(msg.landed_state, str(msg.landed_state))
        elif t == "SIM_STATE":
            s.true_alt_m = msg.alt
            s.true_climb_mps = -msg.vd
        elif t == "VFR_HUD":
            s.thrust_pct = msg.throttle
        elif t == "ESTIMATOR_STATUS":
            s.est_ratio = msg.pos_vert_ratio
        elif t == "STATUSTEXT":
            s.texts.append(msg.text)
            del s.texts[:-100]
        elif t == "PARAM_VALUE":
            self.params[msg.param_id] = msg.param_value
        for fn in self.listeners:
            fn(msg)

    def recv(self, types=None, timeout_s: float = 1.0):
        """The next message (of ``types`` if given) within ``timeout_s`` of wall time, or None."""
        end = time.monotonic() + timeout_s
        while True:
            self._heartbeat()
            if self.watchdog is not None:
                why = self.watchdog()
                if why:
                    raise VehicleError(why)
            left = end - time.monotonic()
            if left <= 0:
                return None
            msg = self.conn.recv_match(blocking=True, timeout=min(left, 0.2))
            if msg is None:
                continue
            if msg.get_type() == "BAD_DATA":
                continue
            self._update(msg)
            if types is None or msg.get_type() in types:
                return msg

    def pump(self, wall_s: float = 0.0) -> None:
        """Read everything waiting (for up to ``wall_s``)."""
        end = time.monotonic() + wall_s
        while True:
            self._heartbeat()
            left = end - time.monotonic()
            # pymavlink checks a timeout before it reads: a zero timeout would never read anything.
            msg = self.conn.recv_match(blocking=left > 0, timeout=min(0.05, left) if left > 0 else None)
            if msg is not None:
                self._update(msg)
            now = time.monotonic()
            if now >= end and (msg is None or wall_s > 0 or now >= end + 0.25):
                return  # (a fast vehicle may never leave the socket empty: bounded all the same)

    def catch_up(self, wall_s: float = 2.0) -> bool:
        """Read everything the vehicle sent before now, so what follows is current. A link nobody read for a
        while holds stale messages (a lockstep vehicle fills a socket buffer in a few vehicle seconds, and then
        the newest are the ones dropped); a wait that started on them would judge old states and time its limit
        from an old clock. The marker is a TIMESYNC request: the vehicle answers it after all it had queued.
        Re-sent every 0.2 s (a full buffer drops the answer). False if no answer came within ``wall_s``; a
        vehicle that has never answered one is taken not to support TIMESYNC and is not asked again."""
        if self._timesync is False:
            self.pump()
            return False
        token = self._sync_token = self._sync_token + 1
        end = time.monotonic() + wall_s
        resend = 0.0
        while True:
            now = time.monotonic()
            if now >= end:
                if self._timesync is None:
                    self._timesync = False
                return False
            if now >= resend:
                self.conn.mav.timesync_send(0, token)
                resend = now + 0.2
            msg = self.recv(("TIMESYNC",), timeout_s=min(0.2, end - now))
            if msg is not None and msg.tc1 != 0 and msg.ts1 == token:
                self._timesync = True
                return True

    def expect(self, msg_type: str, since: int, wall_s: float = 2.0):
        """The newest ``msg_type`` once more than ``since`` of them have arrived (``since`` from :attr:`counts`)."""
        end = time.monotonic() + wall_s
        while self.counts.get(msg_type, 0) <= since:
            if time.monotonic() >= end:
                return None
            self.recv(timeout_s=0.1)
        return self.latest[msg_type]

    def wait(
        self,
        predicate: Callable[[VehicleState], bool],
        vehicle_s: float,
        what: str = "condition",
        wall_s: float | None = None,
        hold_s: float = 0.0,
        caught_up: bool = False,
    ) -> VehicleState:
        """Until ``predicate(state)`` has held for ``hold_s`` of vehicle time; fail after ``vehicle_s`` of vehicle
        time or ``wall_s`` of wall time (default: the client's timeout plus the vehicle span at 1x). It first
        reads up to now (:meth:`catch_up`) unless the caller just did (``caught_up``)."""
        wall_end = time.monotonic() + (wall_s if wall_s is not None else self.timeout_s + vehicle_s)
        if not caught_up:
            self.catch_up(wall_s=min(2.0, max(wall_end - time.monotonic(), 0.0)))  # judge current states only
        start_t = None
        held_since = None
        while time.monotonic() < wall_end:
            msg = self.recv(timeout_s=0.5)
            if msg is None:
                continue
            s = self.state
            if math.isnan(s.time_s):
                continue
            if start_t is None:
                start_t = s.time_s
            if predicate(s):
                if held_since is None:
                    held_since = s.time_s
                if s.time_s - held_since >= hold_s:
                    return dataclasses.replace(s, texts=list(s.texts))  # a snapshot, not the live state
            else:
                held_since = None
            if s.time_s - start_t > vehicle_s:
                raise WaitTimeout(f"{what}: not reached within {vehicle_s:g} s of vehicle time ({self._last(s)})")
        raise WaitTimeout(f"{what}: not reached within the wall-clock timeout ({self._last(self.state)})")

    @staticmethod
    def _last(s: VehicleState) -> str:
        return (
            f"last seen at t = {s.time_s:.2f} s: alt {s.alt_m:.2f} m, true alt {s.true_alt_m:.2f} m, "
            f"{s.mode}, {'armed' if s.armed else 'disarmed'}, {s.landed}"
        )

    # -- commands ------------------------------------------------------------------------------------
    def command(
        self, command: int, *params: float, retries: int = 3, ack_timeout_s: float = 1.0, check: bool = True
    ) -> int:
        """COMMAND_LONG with retransmission (confirmation field counts up); returns the MAV_RESULT."""
        p = list(params) + [0.0] * (7 - len(params))
        n_texts = len(self.state.texts)
        for attempt in range(retries + 1):
            self.conn.mav.command_long_send(self.sysid or 1, self.compid, command, attempt, *p)
            end = time.monotonic() + ack_timeout_s
            while time.monotonic() < end:
                msg = self.recv(("COMMAND_ACK",), timeout_s=end - time.monotonic())
                if msg is not None and msg.command == command:
                    if check and msg.result != mavlink.MAV_RESULT_ACCEPTED:
                        self.pump(0.05)
                        reason = "; ".join(self.state.texts[n_texts:])
                        raise CommandError(command, msg.result, reason)
                    return msg.result
        raise CommandError(command, None, f"after {retries + 1} tries")

    def arm(self, force: bool = False) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)

    def disarm(self, force: bool = False) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)

    def set_mode(self, name: str) -> None:
        mode = MODES.get(name.upper())
        if mode is None:
            raise VehicleError(f"unknown mode {name!r}: use one of {', '.join(MODES)}")
        self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def takeoff(self, alt_m: float) -> None:
        self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, alt_m)

    def land(self) -> None:
        self.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)

    def change_altitude(self, alt_m: float) -> None:
        self.command(mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, alt_m, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT)

    def set_message_rate(self, msg_id: int, rate_hz: float) -> None:
        self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz if rate_hz > 0 else -1)

    # -- parameters ----------------------------------------------------------------------------------
    def param_get(self, name: str, timeout_s: float = 2.0, retries: int = 3) -> float:
        name = name.upper()
        for _ in range(retries):
            self.conn.mav.param_request_read_send(self.sysid or 1, self.compid, name.encode(), -1)
            end = time.monotonic() + timeout_s / retries
            while time.monotonic() < end:
                msg = self.recv(("PARAM_VALUE",), timeout_s=end - time.monotonic())
                if msg is not None and msg.param_id == name:
                    return msg.param_value
        raise VehicleError(f"parameter {name}: no PARAM_VALUE (unknown name?)")

    def param_set(self, name: str, value: float, timeout_s: float = 2.0, retries: int = 3) -> float:
        """Set and return the echoed value; raises :class:`VehicleError` if the echo differs (rejected)."""
        name = name.upper()
        n_texts = len(self.state.texts)
        for _ in range(retries):
            self.conn.mav.param_set_send(
                self.sysid or 1, self.compid, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32
            )
            end = time.monotonic() + timeout_s / retries
            while time.monotonic() < end:
                msg = self.recv(("PARAM_VALUE",), timeout_s=end - time.monotonic())
                if msg is not None and msg.param_id == name:
                    if not math.isclose(msg.param_value, float(value), rel_tol=1e-6, abs_tol=1e-9):
                        self.pump(0.05)
                        reason = "; ".join(self.state.texts[n_texts:]) or "rejected"
                        raise VehicleError(f"parameter {name} = {value}: {reason} (value stays {msg.param_value:g})")
                    return msg.param_value
        raise VehicleError(f"parameter {name}: no PARAM_VALUE echo (unknown name?)")

    def param_list(self, timeout_s: float = 5.0) -> dict[str, float]:
        """Full download by PARAM_REQUEST_LIST, re-reading missing indices individually."""
        got: dict[int, tuple[str, float]] = {}
        count = None
        self.conn.mav.param_request_list_send(self.sysid or 1, self.compid)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and (count is None or len(got) < count):
            msg = self.recv(("PARAM_VALUE",), timeout_s=0.3)
            if msg is None:
                if count is not None:
                    for i in range(count):
                        if i not in got:
                            self.conn.mav.param_request_read_send(self.sysid or 1, self.compid, b"", i)
                continue
            count = msg.param_count
            got[msg.param_index] = (msg.param_id, msg.param_value)
        if count is None or len(got) < count:
            raise VehicleError(f"parameter download incomplete: {len(got)} of {count}")
        return {name: value for _i, (name, value) in sorted(got.items())}

    # -- flights -------------------------------------------------------------------------------------
    def wait_ready(self, vehicle_s: float = 10.0, wall_s: float | None = None) -> None:
        """Until the vehicle reports itself ready to arm (pre-arm checks pass: SYS_STATUS health bit), judged
        on SYS_STATUS received from now on (an earlier "ready" says nothing after a reboot)."""
        ready = {"ok": False}

        def on_msg(msg):
            if msg.get_type() == "SYS_STATUS":
                ready["ok"] = bool(msg.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)

        self.catch_up(wall_s=2.0 if wall_s is None else min(2.0, wall_s))  # queued SYS_STATUS predate "now"
        self.listeners.append(on_msg)
        try:
            self.wait(lambda _s: ready["ok"], vehicle_s, "pre-arm checks", wall_s=wall_s, caught_up=True)
        finally:
            self.listeners.remove(on_msg)

    def wait_altitude(
        self,
        alt_m: float,
        tol_m: float,
        hold_s: float,
        vehicle_s: float,
        truth: bool = False,
        wall_s: float | None = None,
    ) -> VehicleState:
        def near(s):
            ok = abs(s.alt_m - alt_m) <= tol_m
            return ok and (not truth or abs(s.true_alt_m - alt_m) <= tol_m)

        return self.wait(
            near, vehicle_s, f"altitude {alt_m:g} ± {tol_m:g} m for {hold_s:g} s", hold_s=hold_s, wall_s=wall_s
        )

    def wait_landed(self, vehicle_s: float = 60.0, disarmed: bool = True, wall_s: float | None = None) -> VehicleState:
        return self.wait(
            lambda s: s.landed == "ON_GROUND" and (not disarmed or not s.armed),
            vehicle_s,
            "landed" + (" and disarmed" if disarmed else ""),
            wall_s=wall_s,
        )

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:
            pass
