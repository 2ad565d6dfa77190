"""The parameter tests' rig: a ground station and a vehicle's ``ParamService`` joined through real pymavlink
encoding and parsing.

Every request is packed by a "GCS" MAVLink object and parsed by another before it reaches
``ParamService.handle``; every reply is packed by the vehicle's object and parsed again, so the tests see what
a ground station would (REAL32 rounding, 16-char ids, header ids). Spec: mavlink.io/en/services/parameter.html.
"""

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.core.params import PARAMS, ParamSet, as_real32
from autopilot.shell.param_service import ParamService

VEHICLE_SYS, VEHICLE_COMP = 1, 1
GCS_SYS, GCS_COMP = 255, 190
N = len(PARAMS)


class Link:
    """A GCS and a vehicle joined by in-memory byte buffers (like pymavlink's examples/mavtest.py)."""

    def __init__(self, service_kw=None, params=None, gcs_sys=GCS_SYS, gcs_comp=GCS_COMP):
        self.vehicle = mavlink2.MAVLink(None, srcSystem=VEHICLE_SYS, srcComponent=VEHICLE_COMP)
        self.vehicle_rx = mavlink2.MAVLink(None)
        self.texts: list[tuple[int, str]] = []
        self.params = params if params is not None else ParamSet()
        kw = dict(service_kw or {})
        self.service = ParamService(
            self.params, self.vehicle, on_text=lambda sev, text: self.texts.append((sev, text)), **kw
        )
        self.gcs = self.new_gcs(gcs_sys, gcs_comp)

    def new_gcs(self, sysid, compid):
        return Gcs(self, sysid, compid)

    def to_vehicle(self, gcs, msg):
        parsed = self.vehicle_rx.parse_buffer(bytes(msg.pack(gcs.mav)))
        assert parsed and len(parsed) == 1
        return self.service.handle(parsed[0], gcs.on_reply, gcs.on_broadcast)

    def poll_all(self, max_msgs=50, limit_calls=1000):
        for _ in range(limit_calls):
            if not self.service.downloads_pending:
                return
            self.service.poll(max_msgs)
        raise AssertionError("download never finished")


class Gcs:
    def __init__(self, link, sysid, compid):
        self.link = link
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = mavlink2.MAVLink(None)
        self.replies = []
        self.broadcasts = []

    def _wire(self, msg):
        parsed = self.rx.parse_buffer(bytes(msg.pack(self.link.vehicle)))
        assert parsed and len(parsed) == 1
        m = parsed[0]
        assert (m.get_srcSystem(), m.get_srcComponent()) == (VEHICLE_SYS, VEHICLE_COMP)
        return m

    def on_reply(self, msg):
        self.replies.append(self._wire(msg))

    def on_broadcast(self, msg):
        self.broadcasts.append(self._wire(msg))

    def send(self, msg):
        return self.link.to_vehicle(self, msg)

    def request_list(self, target=(VEHICLE_SYS, VEHICLE_COMP)):
        return self.send(self.mav.param_request_list_encode(*target))

    def read(self, name=b"", index=-1, target=(VEHICLE_SYS, VEHICLE_COMP)):
        return self.send(self.mav.param_request_read_encode(*target, name, index))

    def set(self, name, value, target=(VEHICLE_SYS, VEHICLE_COMP)):
        return self.send(self.mav.param_set_encode(*target, name, value, mavlink2.MAV_PARAM_TYPE_REAL32))

    def read_value(self, name):
        """The value as a GCS would learn it: PARAM_REQUEST_READ by name, one PARAM_VALUE back."""
        before = len(self.replies)
        self.read(name.encode())
        new = self.replies[before:]
        assert len(new) == 1 and new[0].param_id == name
        return new[0].param_value


def default_wire(name):
    return as_real32(next(s.default for s in PARAMS if s.name == name))
