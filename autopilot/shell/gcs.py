"""A ground station's requests about its link: telemetry rates (REQUEST_DATA_STREAM), TIMESYNC, PING and
SETUP_SIGNING. The other messages have their own services (:mod:`.commands`, :mod:`.targets`, :mod:`.presence`,
:mod:`.param_service`, :mod:`.mission_service`, :mod:`.ftp`); :mod:`.inbound` routes each to its one handler.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from autopilot.core.flight import FlightCore, Severity
from autopilot.wire.dialect import MAV

from .outbox import Reply
from .streams import DATA_STREAM_GROUPS, StreamTables


class LinkRequests:
    """Collaborators: the flight core (signing only while disarmed), the per-link rate tables, the vehicle clock
    (TIMESYNC), the STATUSTEXT callable, a signing callable (``set_signing_key(key) -> (ok, text)``) and where a
    TIMESYNC heard goes, a request or an answer (``on_sync(msg, link)``: the clock's hold, :mod:`.clock_hold`)."""

    def __init__(
        self,
        core: FlightCore,
        streams: StreamTables,
        vehicle_time: Callable[[], float],
        text: Callable[..., None],
        set_signing_key: Callable[[bytes], tuple[bool, str]],
        on_sync: Callable[[Any, Any], None] = lambda _msg, _link: None,
    ) -> None:
        self.core = core
        self.streams = streams
        self.vehicle_time = vehicle_time
        self.text = text
        self.set_signing_key = set_signing_key
        self.on_sync = on_sync

    def handlers(self) -> dict[str, Callable[[Any, Reply], None]]:
        return {
            "REQUEST_DATA_STREAM": self.on_request_data_stream,
            "TIMESYNC": self.on_timesync,
            "PING": self.on_ping,
            "SETUP_SIGNING": self.on_setup_signing,
        }

    def on_request_data_stream(self, msg: Any, reply: Reply) -> None:
        names: list[str] = []
        if msg.req_stream_id == MAV.MAV_DATA_STREAM_ALL:
            for group in DATA_STREAM_GROUPS.values():
                names.extend(group)
        else:
            names.extend(DATA_STREAM_GROUPS.get(msg.req_stream_id, ()))
        streams = self.streams.own(reply.link)
        for name in set(names):
            streams.set_rate(name, float(msg.req_message_rate) if msg.start_stop else 0.0)

    def on_timesync(self, msg: Any, reply: Reply) -> None:
        self.on_sync(msg, reply.link)  # an answer: a client's progress; a request: a client that speaks TIMESYNC
        if msg.tc1 != 0:
            return  # an answer to our request
        now_ns = int(self.vehicle_time() * 1e9)
        reply(reply.mav.timesync_encode(now_ns, msg.ts1))

    def on_ping(self, msg: Any, reply: Reply) -> None:
        if msg.target_system != 0:
            return  # a response, not a request
        reply(reply.mav.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    def on_setup_signing(self, msg: Any, reply: Reply) -> None:
        if self.core.armed:
            ok, text = False, "Signing: disarm first"
        else:
            ok, text = self.set_signing_key(bytes(msg.secret_key))
        self.text(Severity.NOTICE if ok else Severity.WARNING, text)
