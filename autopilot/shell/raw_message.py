"""A sim-link message kept as the bytes it came in (:class:`RawMessage`), decoded by pymavlink only when a field is
asked for. Not compiled (``autopilot.native``): it subclasses ``tuple``, which mypyc cannot, and keeps its decoded
message in its instance dict."""

from __future__ import annotations

from autopilot.core.hotpath import new_record


class RawMessage(tuple):
    """A received frame kept as its bytes (for the tlog); pymavlink decodes it only when a field is asked for
    (e.g. SIM_STATE forwarded to the GCS), so it behaves like the message pymavlink would have returned.

    A tuple (the bytes, the type's name, the decoder) built with ``raw_message``: every frame's messages are, and a
    tuple's constructor runs no Python code; the decoded message is cached in the instance's dict."""

    def get_msgbuf(self) -> bytes:
        return self[0]

    def get_type(self) -> str:
        return self[1]

    def decoded(self):
        d = self.__dict__
        msg = d.get("msg")
        if msg is None:
            msg = d["msg"] = self[2].decode(bytearray(self[0]))
        return msg

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        return self.decoded().pack(mav, force_mavlink1=force_mavlink1)

    def __getattr__(self, name: str):
        return getattr(self.decoded(), name)


def raw_message(buf: bytes, type_name: str, decoder) -> RawMessage:
    """A :class:`RawMessage` of ``buf``, its message type ``type_name``, decoded with ``decoder`` when asked."""
    return new_record(RawMessage, (buf, type_name, decoder))
