"""The downlink: which telemetry goes out on a tick, framed once for every link due, and the heartbeat.

Each message due on a tick is built and framed once and written to every link whose rate table has it due, a
link's messages of the tick in one write (one datagram on UDP);
messages without a text field go through the fast framer (byte for byte what pymavlink packs), the rest and
every signed frame through pymavlink. SIM_STATE is the sim's frame re-addressed. The controller and estimator
internals go to the .tlog at the log rate even when no link streams them, from the log component
(``MAV_COMP_ID_LOG``) with their own sequence, so a ground station never sees a gap in the autopilot's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from autopilot.wire.dialect import MAV
from autopilot.wire.framing import Frame, WireSpec, extended_frame, frame_v2

from .links import Link
from .outbox import Outbox
from .streams import LOG_STREAMS, Streams, StreamTables
from .telemetry import EXTENSIONS, Builder, Snapshot, sim_state_raw

LOG_RATE_HZ = 10.0  # controller/estimator internals in the tlog; truth and u are logged every tick
_SIM_STATE_ID, _SIM_STATE_EXTRA = MAV.MAVLINK_MSG_ID_SIM_STATE, MAV.MAVLink_sim_state_message.crc_extra


class Downlink:
    def __init__(
        self,
        builder: Builder,
        outbox: Outbox,
        streams: StreamTables,
        links: list[Link],
        log_mav: Any,
        snapshot: Callable[[], Snapshot],
    ) -> None:
        self.builder = builder
        self.outbox = outbox
        self.streams = streams
        self.links = links
        self.log_mav = log_mav  # the log component's codec (identity and sequence of the log-only frames)
        self.log_streams = Streams({name: LOG_RATE_HZ for name in LOG_STREAMS})
        self.snapshot = snapshot

    def encode(self, name: str, snap: Snapshot, mav: Any) -> Frame | None:
        """Message ``name`` framed with ``mav``'s identity and sequence number (neither counted nor logged here);
        None for a name we do not build."""
        if name == "SIM_STATE":
            raw = sim_state_raw(snap)
            if raw is None:
                return None
            frame = raw.get_msgbuf()
            if mav.signing.sign_outgoing or frame[0] != 0xFD or frame[2] != 0:
                return raw.pack(mav)  # signing on, or a MAVLink 1 / signed frame from the sim
            # The sim's unsigned MAVLink 2 frame re-addressed: its payload as received (wire order, trimmed).
            return frame_v2(
                mav.seq, mav.srcSystem, mav.srcComponent, _SIM_STATE_ID, _SIM_STATE_EXTRA, bytes(frame[10:-2])
            )
        entry = self.builder.fields(name, snap)
        if entry is None:
            return None
        cls, fields = entry
        spec = WireSpec.of(cls)
        extension = EXTENSIONS.get(name)
        if extension is not None and spec is not None:
            return extended_frame(spec, mav.seq, mav.srcSystem, mav.srcComponent, fields, extension(snap), mav.signing)
        if spec is None or mav.signing.sign_outgoing:
            return cls(*fields).pack(mav)
        return spec.frame(mav.seq, mav.srcSystem, mav.srcComponent, fields)

    def frame(self, name: str, snap: Snapshot) -> Frame | None:
        """Message ``name`` framed for every link, counted and logged like every frame we send."""
        buf = self.encode(name, snap, self.outbox.mav)
        return self.outbox.sent(buf) if buf is not None else None

    def build(self, name: str) -> Any:
        """Message ``name`` as a pymavlink object from the vehicle as it is now (REQUEST_MESSAGE and the like)."""
        return self.builder.build(name, self.snapshot())

    def protocol_version(self) -> Frame:
        """PROTOCOL_VERSION, framed by hand (pymavlink's dialects lack it), counted and logged."""
        return self.outbox.protocol_version()

    def heartbeat(self) -> None:
        self.send_to_all("HEARTBEAT")

    def send_to_all(self, name: str) -> None:
        """Message ``name`` now on every link, whatever its stream rates (HEARTBEAT; MISSION_CURRENT on a change)."""
        buf = self.frame(name, self.snapshot())
        if buf is not None:
            self.outbox.write(buf)

    def send_now(self, name: str) -> None:
        """Stream ``name`` out of turn, now, on every link that streams it (a link that switched it off gets
        nothing): for a change a ground station should see at once, e.g. the landed state."""
        buf = None
        for link in self.links:
            if link.streams.rates_hz.get(name, 0.0) > 0.0:
                if buf is None:
                    buf = self.frame(name, self.snapshot())
                    if buf is None:
                        return
                self.outbox.to_link(buf, link)

    def run(self, t_s: float) -> None:
        """The streams due at vehicle time ``t_s`` on every link, and the log streams."""
        frames: dict[str, Frame | None] = {}  # each message built and packed once per tick, for every link due
        to_link = self.outbox.to_link_many
        snap = None
        default = self.streams.default
        shared_due = None
        for link in self.links:
            if link.streams is default:
                if shared_due is None:
                    shared_due = default.due(t_s)
                due = shared_due
            else:
                due = link.streams.due(t_s)
            if not due:  # most ticks
                continue
            if snap is None:
                snap = self.snapshot()
            bufs = []
            for name in due:
                if name not in frames:
                    frames[name] = self.frame(name, snap)
                buf = frames[name]
                if buf is not None:
                    bufs.append(buf)
            if bufs:
                to_link(bufs, link)  # the link's messages of this tick in one write
        tlog = self.outbox.tlog
        if tlog:
            log_mav = self.log_mav
            for name in self.log_streams.due(t_s):
                if name not in frames:  # a link sent it this tick: already in the log
                    if snap is None:
                        snap = self.snapshot()
                    buf = self.encode(name, snap, log_mav)
                    if buf is not None:  # (every log stream is one the builder builds)
                        self.outbox.log_only(buf, log_mav, t_s)
