"""A small ground-station client over pymavlink: connect, follow the vehicle's state, command, wait.

Connecting is one loop (:meth:`VehicleClient.connect`): open the link, retrying a TCP server that does not
accept yet, then wait for the autopilot's HEARTBEAT, all within one wall-clock budget: the client's
``deadline`` when it has one (the command-line tools' ``--timeout``), otherwise ``timeout_s``. Waits run on the
*vehicle's* clock (``time_boot_ms`` of its messages), with a wall-clock limit as well, so they are right at any
lockstep speed and never hang: "held within ±tol for N s of vehicle time", as ArduPilot's autotest does.
Commands follow the MAVLink command protocol: resent on a missing ACK, and a non-accepted result raises
:class:`CommandError` carrying the vehicle's STATUSTEXT reason.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

# Re-exported (noqa F401): users and the pytest plugin import the client's whole vocabulary from here.
from . import link
from .command_protocol import CommandProtocol
from .errors import RESULT_NAMES, RESULTS, CommandError, NoVehicle, VehicleError, WaitTimeout  # noqa: F401
from .link import Deadline
from .mission_protocol import MissionError, MissionProtocol  # noqa: F401
from .param_protocol import ParamProtocol
from .state import IN_AIR_STATES, LANDED, MODE_NAMES, MODES, VehicleState  # noqa: F401

CONNECT_RETRY_S = 0.1  # pacing of a TCP connect's retries while the server is not accepting, not a synchronisation
CONNECT_MARGIN_S = 0.25  # with a deadline, connecting gives up this much before it: the caller closes and reports
CATCH_UP_MAX_S = 30.0  # wall: how long catch_up may read what queued up on a link, while messages keep coming
CATCH_UP_PROBE_S = 10.0  # wall: the same for a vehicle not yet known to answer TIMESYNC (at most once: then it is)
CATCH_UP_QUIET_S = 0.5  # wall: ...and how long after the last of them it goes on waiting for its answer
LANDED_WAIT_S = 3.0  # how long landed_state waits for a first EXTENDED_SYS_STATE (vehicle and wall time)


class VehicleClient(CommandProtocol, ParamProtocol, MissionProtocol):
    def __init__(
        self,
        url: str,
        timeout_s: float = 10.0,
        source_system: int = 255,
        source_component: int = 190,
        heartbeat: bool = True,
        deadline: Deadline | None = None,
    ) -> None:
        """Open the link (``url`` as pymavlink takes it); raises :class:`NoVehicle` if it cannot be opened.

        ``timeout_s``: the connect budget without a deadline, and a wait's wall-clock slack beyond its span of
        vehicle time. ``deadline``: an overall wall-clock budget; connecting and every wait end by it."""
        self.url = url
        self.timeout_s = timeout_s
        self.deadline = deadline
        self.state = VehicleState()
        self.sysid: int | None = None
        self.compid = mavlink.MAV_COMP_ID_AUTOPILOT1
        self._source = (source_system, source_component)
        self._send_hb = heartbeat
        self._hb_wall = 0.0
        self.listeners: list[Callable] = []
        self.params: dict[str, float] = {}
        self.param_types: dict[str, int] = {}  # MAV_PARAM_TYPE of each parameter seen (ParamProtocol)
        self.bytewise = False  # a PX4 vehicle: INT32 parameters encoded bytewise (ParamProtocol), from its HEARTBEAT
        self.latest: dict[str, object] = {}  # the last message of each type
        self.counts: dict[str, int] = {}  # how many of each type have arrived
        self.rx_msgs = 0  # messages read (any type, any sender)
        self.late_acks: dict[int, int] = {}  # see CommandProtocol.command
        # Optional: called while receiving; a non-empty string ends the current wait or command with a VehicleError
        # (e.g. "the vehicle process exited"), so a caller that knows the vehicle is gone need not sit out a timeout.
        # While connecting it ends the connect with NoVehicle.
        self.watchdog: Callable[[], str | None] | None = None
        self._timesync: bool | None = None  # whether the vehicle answers TIMESYNC (catch_up's marker); None: not known
        self._sync_token = time.monotonic_ns() & 0xFFFFFFFFFFFF
        self.conn: Any = None  # the pymavlink connection (mavutil.mavfile)
        self._reach(heartbeat=False)

    # -- connecting ----------------------------------------------------------------------------------
    def connect(self) -> VehicleClient:
        """Wait for the autopilot's HEARTBEAT (raises :class:`NoVehicle`)."""
        self._reach(heartbeat=True)
        return self

    def _connect_budget(self) -> Deadline:
        return self.deadline.sooner(CONNECT_MARGIN_S) if self.deadline is not None else Deadline(self.timeout_s)

    def _reach(self, heartbeat: bool) -> None:
        """The connect loop: open the link if it is not open (a TCP server still starting is retried) and, with
        ``heartbeat``, wait for the autopilot's HEARTBEAT. :class:`NoVehicle` when the budget runs out, when the
        link cannot be opened at all, or as soon as the watchdog says the vehicle is gone."""
        budget = self._connect_budget()
        cause = "no answer"
        while True:
            why = self.watchdog() if self.watchdog is not None else None
            if why:
                raise NoVehicle(why, url=self.url)
            if self.conn is None:
                try:
                    self.conn = link.open_link(self.url, *self._source, connect_s=min(1.0, budget.left()))
                except OSError as exc:
                    if not link.retryable(self.url, exc):
                        raise NoVehicle(f"cannot open {self.url}: {exc.strerror or exc}", url=self.url) from None
                    cause = exc.strerror or str(exc)
                except ValueError as exc:
                    raise NoVehicle(f"cannot open {self.url}: {exc}", url=self.url) from None
                if self.conn is None:
                    if budget.left() <= CONNECT_RETRY_S:
                        raise NoVehicle(
                            f"cannot connect to {self.url}: {cause} (is vtol-sitl running?)",
                            url=self.url,
                            waiting_for="link",
                            cause=cause,
                            budget_s=budget.seconds,
                        )
                    time.sleep(CONNECT_RETRY_S)
                    continue
            if not heartbeat:
                return
            self._heartbeat()
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcComponent() == self.compid and msg.type != mavlink.MAV_TYPE_GCS:
                self.sysid = msg.get_srcSystem()
                self.bytewise = msg.autopilot == mavlink.MAV_AUTOPILOT_PX4
                self.conn.target_system, self.conn.target_component = self.sysid, self.compid
                self._update(msg)
                self._hb_wall = 0.0
                self._heartbeat()  # now that the link has a peer: the vehicle hears a GCS at once
                return
            if budget.left() <= 0.0:
                raise NoVehicle(
                    f"no vehicle heartbeat on {self.url} within {budget.seconds:g} s (is vtol-sitl running?)",
                    url=self.url,
                    waiting_for="heartbeat",
                    budget_s=budget.seconds,
                )

    # -- receiving -----------------------------------------------------------------------------------
    def _heartbeat(self) -> None:
        now = time.monotonic()
        if self._send_hb and now - self._hb_wall >= 1.0:
            self._hb_wall = now
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def _update(self, msg) -> None:
        self.rx_msgs += 1
        t = msg.get_type()
        if t == "TIMESYNC" and msg.tc1 == 0 and msg.get_srcSystem() == self.sysid:
            # A request from the vehicle: answered as MAVLink asks (tc1 our time, ts1 echoed). A lockstep vehicle that
            # holds its clock for this link (``--gcs-sync``) learns from the answer how far we have read.
            self.conn.mav.timesync_send(time.monotonic_ns(), msg.ts1)
        if t.startswith("UNKNOWN_"):
            # pymavlink keeps messages missing from its dialect (e.g. PROTOCOL_VERSION) raw, without a header.
            for fn in self.listeners:
                fn(msg)
            return
        if self.sysid is not None and msg.get_srcSystem() != self.sysid:
            return
        self.latest[t] = msg
        self.counts[t] = self.counts.get(t, 0) + 1
        self.state.apply(msg, t, self.compid)
        if t == "PARAM_VALUE":
            self.params[msg.param_id] = self.param_value(msg)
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
            msg = self._recv_match(blocking=True, timeout=min(left, 0.2))
            if msg is None:
                continue
            if msg.get_type() == "BAD_DATA":
                continue
            self._update(msg)
            if types is None or msg.get_type() in types:
                return msg

    def _recv_match(self, **kwargs):
        """The connection's next message; over TCP a connection the vehicle closed (a reboot, a restart) is opened
        again within the connect budget, and the call returns None."""
        try:
            return self.conn.recv_match(**kwargs)
        except OSError:
            if not self.url.startswith("tcp:"):
                raise
        self.close()
        self.conn = None
        self._reach(heartbeat=False)
        self.conn.target_system, self.conn.target_component = self.sysid or 1, self.compid
        return None

    def pump(self, wall_s: float = 0.0) -> None:
        """Read everything waiting (for up to ``wall_s``)."""
        end = time.monotonic() + wall_s
        while True:
            self._heartbeat()
            left = end - time.monotonic()
            # pymavlink checks a timeout before it reads: a zero timeout would never read anything.
            msg = self._recv_match(blocking=left > 0, timeout=min(0.05, left) if left > 0 else None)
            if msg is not None:
                self._update(msg)
            now = time.monotonic()
            if now >= end and (msg is None or wall_s > 0 or now >= end + 0.25):
                return  # (a fast vehicle may never leave the socket empty: bounded all the same)

    def vehicle_time(self, wall_s: float = 10.0) -> float:
        """The vehicle's time (s), once a message has carried it: a client just connected, or one whose vehicle's
        clock a lossless client holds (its catch-up answered, no telemetry yet), may have none. Reads for up to
        ``wall_s``; :class:`VehicleError` if none comes. What a command measures from must not be NaN."""
        end = time.monotonic() + wall_s
        while not math.isfinite(self.state.time_s):
            if time.monotonic() >= end:
                raise VehicleError(f"no message with the vehicle's time within {wall_s:g} s of wall time")
            self.pump(0.1)
        return self.state.time_s

    def catch_up(self, wall_s: float = 2.0, max_wall_s: float = CATCH_UP_MAX_S) -> bool:
        """Read everything the vehicle sent before now, so what follows is current. A link nobody read for a
        while holds stale messages (a lockstep vehicle fills a socket buffer in a few vehicle seconds, and then
        the newest are the ones dropped); a wait that started on them would judge old states and time its limit
        from an old clock. The marker is a TIMESYNC request: the vehicle answers it after all it had queued.
        Re-sent every 0.2 s (a full buffer drops the answer). False if no answer came within ``wall_s``; a
        vehicle that has never answered one is taken not to support TIMESYNC and is not asked again. While messages
        keep coming it is given more time, up to ``max_wall_s`` (``CATCH_UP_PROBE_S`` for one not yet known to
        answer): what queued up on a link while its client was busy is read through to the answer (a loaded machine
        reads it slowly)."""
        if self._timesync is False:
            self.pump()
            return False
        token = self._sync_token = self._sync_token + 1
        start = time.monotonic()
        end = start + wall_s
        cap = start + max(wall_s, max_wall_s if self._timesync else min(max_wall_s, CATCH_UP_PROBE_S))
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
            n_read = self.rx_msgs
            msg = self.recv(("TIMESYNC",), timeout_s=min(0.2, end - now))
            if msg is not None and msg.tc1 != 0 and msg.ts1 == token:
                self._timesync = True
                return True
            if self.rx_msgs > n_read:
                end = min(cap, max(end, time.monotonic() + CATCH_UP_QUIET_S))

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
        time or ``wall_s`` of wall time (default: the client's timeout plus the vehicle span at 1x, or what is left
        of the deadline; never past the deadline). It first reads up to now (:meth:`catch_up`) unless the caller
        just did (``caught_up``)."""
        wall_end = time.monotonic() + self._wall_s(wall_s, self.timeout_s + vehicle_s)
        if not caught_up:
            left_s = max(wall_end - time.monotonic(), 0.0)
            self.catch_up(wall_s=min(2.0, left_s), max_wall_s=left_s)  # judge current states only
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

    def _wall_s(self, wall_s: float | None, default_s: float) -> float:
        """The wall-clock limit of a wait: ``wall_s`` (default ``default_s``, or all that is left of the deadline),
        never past the deadline."""
        if self.deadline is None:
            return default_s if wall_s is None else wall_s
        left = self.deadline.left()
        return left if wall_s is None else min(wall_s, left)

    @staticmethod
    def _last(s: VehicleState) -> str:
        return (
            f"last seen at t = {s.time_s:.2f} s: alt {s.alt_m:.2f} m, true alt {s.true_alt_m:.2f} m, "
            f"{s.mode}, {'armed' if s.armed else 'disarmed'}, {s.landed}"
        )

    # -- the vehicle's state -------------------------------------------------------------------------
    def landed_state(self) -> str:
        """The landed state (EXTENDED_SYS_STATE), waiting briefly for the first report; UNDEFINED if none comes."""
        if self.state.landed == "UNDEFINED":
            try:
                self.wait(lambda s: s.landed != "UNDEFINED", LANDED_WAIT_S, what="landed state", wall_s=LANDED_WAIT_S)
            except WaitTimeout:
                pass
        return self.state.landed

    def in_the_air(self) -> bool:
        """Taking off, flying or landing; or armed, for a vehicle that reports no landed state."""
        landed = self.landed_state()
        return landed in IN_AIR_STATES or (landed == "UNDEFINED" and self.state.armed)

    # -- flights -------------------------------------------------------------------------------------
    def wait_ready(self, vehicle_s: float = 10.0, wall_s: float | None = None) -> None:
        """Until the vehicle reports itself ready to arm (pre-arm checks pass: SYS_STATUS health bit), judged
        on SYS_STATUS received from now on (an earlier "ready" says nothing after a reboot)."""
        ready = {"ok": False}

        def on_msg(msg):
            if msg.get_type() == "SYS_STATUS":
                ready["ok"] = bool(msg.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)

        self.catch_up(wall_s=min(2.0, self._wall_s(wall_s, 2.0)))  # queued SYS_STATUS predate "now"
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
        if self.conn is None:
            return
        try:
            self.conn.close()
        except Exception:
            pass
