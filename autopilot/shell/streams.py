"""Telemetry rates: the default stream table, REQUEST_DATA_STREAM's groups, and the per-link rate tables behind
SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM (MAVLink "Message Interval" service). Rates run on vehicle time.
"""

from __future__ import annotations

import heapq
from typing import Any

from autopilot.wire.dialect import MAV

# Default GCS stream rates (Hz, vehicle time). 0 = only on request.
DEFAULT_RATES_HZ: dict[str, float] = {
    "SYS_STATUS": 2.0,
    "GLOBAL_POSITION_INT": 10.0,
    "LOCAL_POSITION_NED": 10.0,
    "ALTITUDE": 10.0,
    "ATTITUDE": 4.0,
    "VFR_HUD": 4.0,
    "EXTENDED_SYS_STATE": 2.0,
    "HOME_POSITION": 0.5,
    "SYSTEM_TIME": 2.0,
    "SERVO_OUTPUT_RAW": 4.0,
    "SCALED_PRESSURE": 4.0,
    "PID_TUNING": 4.0,
    "ESTIMATOR_STATUS": 2.0,
    "POSITION_TARGET_LOCAL_NED": 4.0,
    "SIM_STATE": 10.0,  # SITL only: the sim's truth, forwarded for tests and logs (never used in control)
    "AUTOPILOT_VERSION": 0.0,
    "GPS_RAW_INT": 2.0,
    "BATTERY_STATUS": 1.0,  # QGC re-requests the streams when BATTERY_STATUS is missing for 10 s
    "MISSION_CURRENT": 1.0,  # also sent at once on every change (mission_service.MissionService.notify)
    "EKF_STATUS_REPORT": 1.0,  # MAVProxy's and QGC's EKF indicator (ArduPilot sends it in EXTRA3)
    "DISTANCE_SENSOR": 4.0,  # only once a rangefinder has reported
    # The IMU's, only once it has reported: RAW_IMU in RAW_SENSORS at SCALED_PRESSURE's rate, VIBRATION in EXTRA3 at
    # EKF_STATUS_REPORT's, SCALED_IMU on request (ArduCopter streams SCALED_IMU2/3, the other IMUs', not the first's).
    "RAW_IMU": 4.0,
    "VIBRATION": 1.0,
    "SCALED_IMU": 0.0,
}

HEARTBEAT_HZ = 1.0  # on vehicle time and on wall time (the scheduler's either-clock task)

# Messages written to the tlog at the log rate regardless of GCS rates (controller/estimator internals).
LOG_STREAMS = ("LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED", "PID_TUNING", "ALTITUDE", "ESTIMATOR_STATUS")

# REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) mapped onto our messages, as ArduPilot groups them.
DATA_STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    # ArduPilot streams MISSION_CURRENT in EXTENDED_STATUS too.
    MAV.MAV_DATA_STREAM_EXTENDED_STATUS: (
        "SYS_STATUS",
        "EXTENDED_SYS_STATE",
        "SYSTEM_TIME",
        "GPS_RAW_INT",
        "MISSION_CURRENT",
    ),
    MAV.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    MAV.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE", "PID_TUNING"),
    MAV.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    # ArduPilot: GPS_RAW_INT in EXTENDED_STATUS, BATTERY_STATUS in EXTRA3 (GCS_Mavlink.cpp's stream tables).
    MAV.MAV_DATA_STREAM_EXTRA3: (
        "ALTITUDE",
        "ESTIMATOR_STATUS",
        "SCALED_PRESSURE",
        "BATTERY_STATUS",
        "EKF_STATUS_REPORT",
        "DISTANCE_SENSOR",
        "VIBRATION",
    ),  # fmt: skip
    MAV.MAV_DATA_STREAM_RAW_SENSORS: ("SCALED_PRESSURE", "RAW_IMU"),
    MAV.MAV_DATA_STREAM_RAW_CONTROLLER: ("SERVO_OUTPUT_RAW", "POSITION_TARGET_LOCAL_NED"),
    MAV.MAV_DATA_STREAM_RC_CHANNELS: ("SERVO_OUTPUT_RAW",),
}


class Streams:
    """Per-message intervals. ``due(t)`` lists the names whose time has come on vehicle time ``t``.

    The next send times sit in a heap, so a tick with nothing due costs one comparison and a tick with one
    message due one pop, whatever the number of streams."""

    def __init__(
        self,
        defaults: dict[str, float] | None = None,
        rates_hz: dict[str, float] | None = None,
        next_s: dict[str, float] | None = None,
    ) -> None:
        self.defaults = dict(defaults or DEFAULT_RATES_HZ)
        self.rates_hz = dict(self.defaults if rates_hz is None else rates_hz)
        # Every stream starts at t = 0, so streams of related rates fall on the same ticks and most ticks send
        # nothing: in realtime each tick that runs the framing code pays for it on a cold cache, so fewer
        # such ticks cost less CPU than streams spread over the second, at the price of a burst of messages at
        # whole seconds.
        self._next_s: dict[str, float] = {n: 0.0 for n in self.rates_hz} if next_s is None else dict(next_s)
        self._heap: list[tuple[float, str]] | None = None  # (next send time, name); rebuilt after a change

    def set_rate(self, name: str, rate_hz: float) -> None:
        self.rates_hz[name] = max(0.0, rate_hz)
        self._next_s[name] = 0.0
        self._heap = None

    def copy(self) -> Streams:
        """The same rates and next send times, as a table of its own."""
        return Streams(self.defaults, self.rates_hz, self._next_s)

    def reset_to_default(self, name: str) -> None:
        self.set_rate(name, self.defaults.get(name, 0.0))

    def interval_us(self, name: str) -> int:
        """MESSAGE_INTERVAL.interval_us (common.xml): the interval, -1 for a stream switched off, 0 for a message
        this vehicle never streams."""
        r = self.rates_hz.get(name)
        if r is None:
            return 0
        return int(1e6 / r) if r > 0 else -1

    def due(self, t_s: float) -> list[str]:
        heap = self._heap
        if heap is None:
            heap = self._heap = [(self._next_s[n], n) for n, r in self.rates_hz.items() if r > 0.0]
            heapq.heapify(heap)
        t = t_s + 1e-9
        if not heap or heap[0][0] > t:
            return []
        out, again = [], []
        while heap and heap[0][0] <= t:
            nxt, name = heapq.heappop(heap)
            period = 1.0 / self.rates_hz[name]
            # The next slot on the stream's own grid; after a gap (e.g. a long tick) no burst to catch up.
            nxt = t_s + period if t_s - nxt > period else nxt + period
            self._next_s[name] = nxt
            again.append((nxt, name))  # back in after the loop: each stream at most once per tick
            out.append(name)
        for entry in again:
            heapq.heappush(heap, entry)
        return out


class StreamTables:
    """The rate table of each ground-station link. Links whose rates were never changed share one table, so its
    due times are worked out once a tick; a rate request gives the requesting link a copy of its own first
    (rates are per link)."""

    def __init__(self, links: list[Any]) -> None:
        self.links = links  # the live list of links (shared with the peers that own it)
        self.default = Streams()

    def attach(self, link: Any) -> None:
        link.streams = self.default  # until a request gives it its own (see own)

    def own(self, link: Any) -> Streams:
        """The link's own rate table, split off the shared default one before its first change."""
        if link.streams is self.default:
            link.streams = self.default.copy()
        return link.streams

    def for_request(self, link: Any | None) -> list[Streams]:
        """The tables a rate request applies to: the requesting link's, or every link's for a scripted one."""
        if link is not None:
            return [self.own(link)]
        tables = {id(lk.streams): lk.streams for lk in self.links} or {0: self.default}
        return list(tables.values())
