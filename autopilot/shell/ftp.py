"""MAVLink FTP, read-only: ArduPilot's packed parameter file ``@PARAM/param.pck``, and FileNotFound for the rest.

Spec: https://mavlink.io/en/services/ftp.html ("File Transfer Protocol (FTP)"); section names below refer to it.
Where the spec leaves a choice, this follows ArduPilot's ``libraries/GCS_MAVLink/GCS_FTP.cpp``, the server that
QGroundControl's ArduPilot plugin and MAVProxy are written against:

- Files: ``@PARAM/param.pck`` (QGroundControl's first request at connect) and ``@PARAM/param.pck?withdefaults=1``
  (MAVProxy's, at connect and for ``param ftp``), packed by :mod:`autopilot.wire.parampck` from the parameter
  values when the file is opened: one snapshot per session, so every read of a download sees the same bytes.
  One leading slash is ignored, as ArduPilot does. Any other path or query is FileNotFound, on which
  QGroundControl falls back to PARAM_REQUEST_LIST at once.
  ListDirectory lists ``@PARAM`` (the file and its size) and ``/`` (the ``@PARAM`` directory); CalcFileCRC32
  gives the file's CRC as ArduPilot computes it (MAVProxy's ``ftp crc`` compares it with a local copy).
- Sessions: the id is the client's (an OpenFileRO's ACK carries the request's session, as ArduPilot does: QGC
  sends 0 and reads the ACK's, MAVProxy picks its own), owned by one requester (link, sysid, compid), one file
  each, at most five at once (ArduPilot's AP_MAVLINK_FTP_MAX_SESSIONS). A second OpenFileRO on an open session
  is NAK Fail (ArduPilot; MAVProxy reads a Fail after its own retry as "already open"); when all are open,
  NoSessionsAvailable. A session idle for 3 s (ArduPilot's FTP_SESSION_TIMEOUT: its client has given up) may be
  opened again or taken over for a new one; one idle for 20 s (FTP_SESSION_KILL_TIMEOUT) is closed. Idle time is
  wall time, as it measures a peer (DESIGN.md section 4), looked at only when an FTP message arrives.
- Answers: every request gets one reply with the request's seq + 1, its session and its opcode as req_opcode;
  a NAK carries the error in data[0] (size 1). A request that repeats the previous one from the same requester
  byte for byte gets the same reply again ("Timeouts/Resending": its reply was lost), which keeps a retried
  OpenFileRO or TerminateSession from failing on its own first success. ACK and NAK from a client are answers,
  not requests: never answered. Sequence numbers are not checked otherwise: clients jump them (QGC continues a
  burst from the last burst reply's seq, MAVProxy's wrap at 256), so any seq is a valid new request.
- BurstReadFile: the file from the offset on, in data replies of the requested size (0: a full 239), seq counting
  up, burst_complete on the last; at most 16 replies, after which the client asks for the next burst, as both
  clients do after a burst_complete that is not the end. The file is a few hundred bytes (two 239-byte
  replies), so a burst is sent in one go from the handler: no scheduler task and no work on the control loop's
  ticks. A burst asked for again is sent again (QGC repeats a burst's seq with a later offset).
- Writes (CreateFile, WriteFile, RemoveFile, CreateDirectory, RemoveDirectory, OpenFileWO, TruncateFile, Rename)
  are FileProtected; unknown opcodes (MAVProxy's ListDirectoryWithTime among them) UnknownCommand; a size beyond
  the 239 data bytes, an empty path or a zero-length read InvalidDataSize; a read on a session not open
  InvalidSession; an offset at or past the end EOF. A payload shorter than 251 bytes is taken as zero-padded, as
  MAVLink 2 trims trailing zeros on the wire.

Socket-free like :class:`~.param_service.ParamService`: its collaborators (the parameter table and a wall clock)
are passed in and :meth:`FtpService.handle` answers through the :class:`~.outbox.Reply` it is given.
The inbound router (:mod:`.inbound`) hands it only the FILE_TRANSFER_PROTOCOL messages addressed to us.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from autopilot.core.params import SPECS, ParamSet
from autopilot.wire import parampck

from .ftp_logs import FtpLogs
from .outbox import Reply

# OpCodes ("OpCodes/Command")
OP_NONE, OP_TERMINATE_SESSION, OP_RESET_SESSIONS, OP_LIST_DIRECTORY, OP_OPEN_FILE_RO, OP_READ_FILE = range(6)
OP_CALC_FILE_CRC32, OP_BURST_READ_FILE = 14, 15
OP_ACK, OP_NAK = 128, 129
WRITE_OPCODES = frozenset(range(6, 14))  # CreateFile .. Rename
# NAK errors ("NAK Error Information")
ERR_FAIL, ERR_INVALID_DATA_SIZE, ERR_INVALID_SESSION, ERR_NO_SESSIONS_AVAILABLE, ERR_EOF = 1, 3, 4, 5, 6
ERR_UNKNOWN_COMMAND, ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = 7, 9, 10

HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst_complete, padding, offset
PAYLOAD_BYTES = 251  # FILE_TRANSFER_PROTOCOL.payload
DATA_BYTES = PAYLOAD_BYTES - HEADER.size  # 239
_U32 = struct.Struct("<I")

PARAM_DIR = "@PARAM"
PARAM_FILE = "param.pck"
PARAM_PATH = f"{PARAM_DIR}/{PARAM_FILE}"
MAX_SESSIONS = 5  # ArduPilot's AP_MAVLINK_FTP_MAX_SESSIONS
SESSION_REUSE_S = 3.0  # wall: an open session idle this long may be taken over (ArduPilot FTP_SESSION_TIMEOUT)
SESSION_EXPIRE_S = 20.0  # wall: an open session idle this long is closed (ArduPilot FTP_SESSION_KILL_TIMEOUT)
BURST_MAX_REPLIES = 16
REPLY_CACHE_REQUESTERS = 8  # requesters whose last reply is kept for a repeated request

Requester = tuple[Any, int, int]  # (link the request came on, its sysid, its compid)
SessionKey = tuple[Any, int, int, int]  # the requester and the session id


@dataclass(frozen=True)
class Request:
    """One FILE_TRANSFER_PROTOCOL payload, decoded ("Payload Format")."""

    seq: int
    session: int
    opcode: int
    size: int
    offset: int
    data: bytes  # all 239 data bytes; ``size`` says how many are meant

    @classmethod
    def parse(cls, payload: bytes) -> Request:
        """From a payload of exactly 251 bytes."""
        seq, session, opcode, size, _req, _burst, _pad, offset = HEADER.unpack_from(payload)
        return cls(seq, session, opcode, size, offset, payload[HEADER.size :])

    def path(self) -> str | None:
        """The path in ``data[:size]`` (up to a NUL), None if empty. Non-ASCII bytes become U+FFFD: no match."""
        raw = self.data[: self.size].split(b"\0", 1)[0]
        return raw.decode("ascii", "replace") if raw else None


@dataclass
class _Session:
    data: bytes  # the file as packed when it was opened
    used_wall_s: float


def reply_payload(
    req: Request, opcode: int, data: bytes = b"", offset: int | None = None, burst_complete: bool = False, n: int = 1
) -> bytes:
    """The payload of the ``n``-th reply to ``req`` (seq = the request's + n): its session, req_opcode = its opcode,
    ``offset`` (default the request's), ``data`` zero-padded to 239 bytes."""
    header = HEADER.pack(
        (req.seq + n) & 0xFFFF,
        req.session,
        opcode,
        len(data),
        req.opcode,
        int(burst_complete),
        0,
        req.offset if offset is None else offset,
    )
    return (header + data).ljust(PAYLOAD_BYTES, b"\0")


def nak(req: Request, error: int) -> list[bytes]:
    return [reply_payload(req, OP_NAK, bytes((error,)))]


def ack(req: Request, data: bytes = b"", offset: int | None = None) -> list[bytes]:
    return [reply_payload(req, OP_ACK, data, offset)]


class FtpService:
    """Serves ``@PARAM/param.pck`` over MAVLink FTP, read-only (see the module docstring for the rules)."""

    def __init__(
        self,
        params: ParamSet,
        wall_time: Callable[[], float],
        max_sessions: int = MAX_SESSIONS,
        logs: FtpLogs | None = None,
    ) -> None:
        self.params = params
        self.logs = logs  # the onboard logs' folder (/APM/LOGS), None: not served
        self._wall_time = wall_time
        self.max_sessions = max_sessions
        self._defaults = {name: spec.default for name, spec in SPECS.items()}
        self._sessions: dict[SessionKey, _Session] = {}
        self._last: dict[Requester, tuple[bytes, list[bytes]]] = {}  # requester -> (request, its replies)
        self._handlers: dict[int, Callable[[Request, Requester, float], list[bytes]]] = {
            OP_NONE: lambda req, who, now: ack(req),  # "Ignored, always ACKed"
            OP_TERMINATE_SESSION: self._terminate,
            OP_RESET_SESSIONS: self._reset,
            OP_LIST_DIRECTORY: self._list,
            OP_OPEN_FILE_RO: self._open,
            OP_READ_FILE: self._read,
            OP_CALC_FILE_CRC32: self._crc32,
            OP_BURST_READ_FILE: self._burst,
        }

    @property
    def open_sessions(self) -> int:
        return len(self._sessions)

    # -- entry point -------------------------------------------------------------------------------------
    def handle(self, msg: Any, reply: Reply) -> None:
        """Answer one FILE_TRANSFER_PROTOCOL message on the link it came from. Never raises on its content."""
        try:
            payload = bytes(msg.payload)[:PAYLOAD_BYTES].ljust(PAYLOAD_BYTES, b"\0")
            who: Requester = (reply.link, int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        except (AttributeError, TypeError, ValueError):
            return  # not a payload of bytes: nothing to answer
        req = Request.parse(payload)
        if req.opcode in (OP_ACK, OP_NAK):
            return  # an answer, not a request
        now = self._wall_time()
        self._expire(now)
        last = self._last.pop(who, None)
        if last is not None and last[0] == payload and req.opcode != OP_BURST_READ_FILE:
            replies = last[1]  # the same request again: its reply was lost
        else:
            replies = self.answer(req, who, now)
        self._last[who] = (payload, replies)  # most recent last, so the oldest requester is dropped first
        if len(self._last) > REPLY_CACHE_REQUESTERS:
            del self._last[next(iter(self._last))]
        for body in replies:
            reply(reply.mav.file_transfer_protocol_encode(0, who[1], who[2], body))

    def answer(self, req: Request, who: Requester, now: float) -> list[bytes]:
        """The reply payloads for one request (one, or a burst's)."""
        if req.size > DATA_BYTES:
            return nak(req, ERR_INVALID_DATA_SIZE)
        handler = self._handlers.get(req.opcode)
        if handler is not None:
            return handler(req, who, now)
        return nak(req, ERR_FILE_PROTECTED if req.opcode in WRITE_OPCODES else ERR_UNKNOWN_COMMAND)

    # -- files -------------------------------------------------------------------------------------------
    def file(self, path: str) -> bytes | None:
        """The bytes of ``path`` now, or None if there is no such file (a query other than withdefaults=0|1 too)."""
        name, _, query = path.partition("?")
        if _without_leading_slash(name) != PARAM_PATH:
            logs = self.logs
            return logs.read(_without_leading_slash(name)) if logs and not query else None  # type: ignore[return-value]
        with_defaults = False
        for part in query.split("&") if query else ():
            key, _, value = part.partition("=")
            if key != "withdefaults" or value not in ("0", "1"):
                return None
            with_defaults = value == "1"
        return parampck.pack(self.params.items(), self._defaults if with_defaults else None)

    def _listing(self, path: str) -> list[bytes] | None:
        """Directory entries ("List Directory": F<name>\\t<size>, D<name>), or None if no such directory."""
        path = path.rstrip("/") or "/"
        if _without_leading_slash(path) == PARAM_DIR:
            return [f"F{PARAM_FILE}\t{len(self.file(PARAM_PATH) or b'')}".encode("ascii")]
        if path == "/":
            return [f"D{PARAM_DIR}".encode("ascii")] + ([b"DAPM"] if self.logs else [])
        return self.logs.listing(_without_leading_slash(path)) if self.logs else None

    # -- sessions ----------------------------------------------------------------------------------------
    def _expire(self, now: float) -> None:
        for key in [k for k, s in self._sessions.items() if now - s.used_wall_s >= SESSION_EXPIRE_S]:
            del self._sessions[key]

    def _session(self, req: Request, who: Requester, now: float) -> _Session | None:
        session = self._sessions.get((*who, req.session))
        if session is not None:
            session.used_wall_s = now
        return session

    def _free_slot(self, now: float) -> bool:
        """Room for one more session, taking over the least recently used if it has been idle long enough."""
        if len(self._sessions) < self.max_sessions:
            return True
        key, oldest = min(self._sessions.items(), key=lambda item: item[1].used_wall_s)
        if now - oldest.used_wall_s < SESSION_REUSE_S:
            return False
        del self._sessions[key]
        return True

    # -- opcodes -----------------------------------------------------------------------------------------
    def _named_file(self, req: Request) -> bytes | list[bytes]:
        """The file the request's path names, or the NAK to answer instead (no path, or no such file)."""
        path = req.path()
        if path is None:
            return nak(req, ERR_INVALID_DATA_SIZE)
        data = self.file(path)
        return nak(req, ERR_FILE_NOT_FOUND) if data is None else data

    def _open(self, req: Request, who: Requester, now: float) -> list[bytes]:
        data = self._named_file(req)
        if isinstance(data, list):
            return data
        key = (*who, req.session)
        current = self._sessions.get(key)
        if current is not None and now - current.used_wall_s < SESSION_REUSE_S:
            return nak(req, ERR_FAIL)  # one file per session
        if current is None and not self._free_slot(now):
            return nak(req, ERR_NO_SESSIONS_AVAILABLE)
        self._sessions[key] = _Session(data, now)
        return ack(req, _U32.pack(len(data)))  # "Reading a File": the ACK's data is the file's length

    def _read(self, req: Request, who: Requester, now: float) -> list[bytes]:
        session = self._session(req, who, now)
        if session is None:
            return nak(req, ERR_INVALID_SESSION)
        if req.size == 0:
            return nak(req, ERR_INVALID_DATA_SIZE)
        if req.offset >= len(session.data):
            return nak(req, ERR_EOF)
        return ack(req, session.data[req.offset : req.offset + req.size], req.offset)

    def _burst(self, req: Request, who: Requester, now: float) -> list[bytes]:
        session = self._session(req, who, now)
        if session is None:
            return nak(req, ERR_INVALID_SESSION)
        data, step = session.data, req.size or DATA_BYTES
        if req.offset >= len(data):
            return nak(req, ERR_EOF)
        replies: list[bytes] = []
        offset = req.offset
        while offset < len(data) and len(replies) < BURST_MAX_REPLIES:
            chunk = data[offset : offset + step]
            last = offset + len(chunk) >= len(data) or len(replies) == BURST_MAX_REPLIES - 1
            replies.append(reply_payload(req, OP_ACK, chunk, offset, burst_complete=last, n=len(replies) + 1))
            offset += len(chunk)
        return replies

    def _terminate(self, req: Request, who: Requester, now: float) -> list[bytes]:
        if self._sessions.pop((*who, req.session), None) is None:
            return nak(req, ERR_INVALID_SESSION)
        return ack(req)

    def _reset(self, req: Request, who: Requester, now: float) -> list[bytes]:
        """ "ResetSessions": this requester's sessions (ArduPilot's scope: other clients' downloads go on)."""
        for key in [k for k in self._sessions if k[:3] == who]:
            del self._sessions[key]
        return ack(req)

    def _list(self, req: Request, who: Requester, now: float) -> list[bytes]:
        path = req.path()
        if path is None:
            return nak(req, ERR_INVALID_DATA_SIZE)
        entries = self._listing(path)
        if entries is None:
            return nak(req, ERR_FILE_NOT_FOUND)
        if req.offset >= len(entries):
            return nak(req, ERR_EOF)  # offset counts entries here
        return ack(req, b"".join(entry + b"\0" for entry in entries[req.offset :]), req.offset)

    def _crc32(self, req: Request, who: Requester, now: float) -> list[bytes]:
        data = self._named_file(req)
        if isinstance(data, list):
            return data
        # ArduPilot's crc_crc32: the reflected CRC-32 from a zero seed, no final inversion (zlib's, undone).
        return ack(req, _U32.pack(zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF))


def _without_leading_slash(path: str) -> str:
    """ArduPilot ignores one leading slash (AP_Filesystem's backend_by_path); QGC's ``mftp://`` URIs keep one."""
    return path[1:] if path.startswith("/") else path
