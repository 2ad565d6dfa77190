"""The onboard logs over MAVLink: LOG_REQUEST_LIST / LOG_ENTRY, LOG_REQUEST_DATA / LOG_DATA, LOG_REQUEST_END and
LOG_ERASE, as ArduPilot's ``AP_Logger_MAVLinkLogTransfer.cpp`` serves them (the server QGroundControl's Log
Download, MAVProxy's ``log`` module and MAVSDK's LogFiles plugin are written against).

- Ids are list positions, 1-based, oldest first (ArduPilot's list entries: QGC takes entry ``id - 1`` of a list of
  ``num_logs``); :class:`~.onboard_log.LogFolder` maps them to the files' numbers. LOG_REQUEST_LIST's range is
  clipped to 1 … num_logs, and LOG_ENTRY's ``last_log_num`` is the clipped end, as ArduPilot sends it. No logs:
  one LOG_ENTRY with id 0, num_logs 0. ``size`` is the file's bytes on disk, ``time_utc`` its modification time.
- LOG_REQUEST_DATA (id, ofs, count) starts or moves the one transfer: LOG_DATA of 90 bytes from ``ofs`` on (the
  last one shorter, zero-padded, its ``count`` the bytes meant), until ``count`` bytes or the end; any offset is
  served (QGC asks in bins of 512 packets at multiples of 90 and re-asks for its holes). An offset at or past the
  end is one LOG_DATA with count 0 (ArduPilot's end of file). An id out of range ends the transfer and is not
  answered, as ArduPilot does: the protocol has no error message.
- LOG_REQUEST_END ends the transfer. LOG_ERASE deletes every log, and ends a transfer, when disarmed; armed it is
  refused with a STATUSTEXT (ArduPilot's AP_Logger_File::EraseAll does nothing while armed), so the log of the
  flight in progress is never erased.
- Pacing: the handlers only record what is asked; :meth:`LogService.poll`, a wall-clock scheduler task, sends at
  most :data:`ENTRIES_PER_RUN` LOG_ENTRY and :data:`DATA_PER_RUN` LOG_DATA per run, between the control ticks.

Socket-free like :class:`~.param_service.ParamService`: it is given the log folder, the onboard log (the number
being written), whether the vehicle is armed and a text callback, and answers through the :class:`~.outbox.Reply`
of the request.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from autopilot.core.records import Severity

from .onboard_log import LogFolder, OnboardLog
from .outbox import Reply

DATA_BYTES = 90  # LOG_DATA.data
ENTRIES_PER_RUN = 10
DATA_PER_RUN = 8
MESSAGES = ("LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END", "LOG_ERASE")


@dataclass
class _Transfer:
    reply: Reply
    log_id: int  # the list position asked for
    number: int  # its file's number
    file: Any
    size: int
    offset: int
    remaining: int
    pending: bool = False  # a request not yet fully answered


class LogService:
    def __init__(
        self,
        folder: LogFolder | None,
        onboard: OnboardLog,
        armed: Callable[[], bool],
        on_text: Callable[..., None],
    ) -> None:
        self.folder, self.onboard, self.armed, self.on_text = folder, onboard, armed, on_text
        self._listing: tuple[Reply, list[int], int, int] | None = None  # (reply, numbers, next id, last id)
        self._transfer: _Transfer | None = None
        self.sent_data = 0  # LOG_DATA sent, ever

    def handlers(self) -> dict[str, Callable[[Any, Reply], None]]:
        return dict.fromkeys(MESSAGES, self.handle)

    @property
    def downloading(self) -> bool:
        return self._transfer is not None and self._transfer.pending

    # -- requests ------------------------------------------------------------------------------------------
    def handle(self, msg: Any, reply: Reply) -> None:
        kind = msg.get_type()
        if kind == "LOG_REQUEST_LIST":
            self._list(int(msg.start), int(msg.end), reply)
        elif kind == "LOG_REQUEST_DATA":
            self._request_data(int(msg.id), int(msg.ofs), int(msg.count), reply)
        elif kind == "LOG_REQUEST_END":
            self.end_transfer()
        elif kind == "LOG_ERASE":
            self._erase()

    def _numbers(self) -> list[int]:
        return self.folder.numbers() if self.folder is not None else []

    def _list(self, start: int, end: int, reply: Reply) -> None:
        numbers = self._numbers()
        if not numbers:
            reply(reply.mav.log_entry_encode(0, 0, 0, 0, 0))
            self._listing = None
            return
        self._listing = (reply, numbers, max(start, 1), min(end, len(numbers)))

    def _request_data(self, log_id: int, offset: int, count: int, reply: Reply) -> None:
        t = self._transfer
        if t is None or t.log_id != log_id:
            self.end_transfer()
            numbers = self._numbers()
            if not 1 <= log_id <= len(numbers):
                return  # no such log: ArduPilot ends the transfer and says nothing
            assert self.folder is not None
            number = numbers[log_id - 1]
            try:
                f = open(self.folder.file(number), "rb")
            except OSError:
                return
            t = self._transfer = _Transfer(reply, log_id, number, f, 0, 0, 0)
        assert self.folder is not None
        t.size = self.folder.size(t.number)  # again: the log being written grows
        t.reply, t.offset, t.pending = reply, offset, True
        t.remaining = max(0, min(count, t.size - offset))

    def _erase(self) -> None:
        if self.armed():
            self.on_text(Severity.WARNING, "Log erase refused while armed")
            return
        self.end_transfer()
        self._listing = None
        if self.folder is None:
            return
        keep = self.onboard.current
        for number in self.folder.numbers():
            if number != keep:
                self.folder.remove(number)
        self.on_text(Severity.INFO, "Logs erased")

    def end_transfer(self) -> None:
        t, self._transfer = self._transfer, None
        if t is not None:
            t.file.close()

    # -- the task ------------------------------------------------------------------------------------------
    def poll(self) -> None:
        """Wall-clock task: the next LOG_ENTRY and LOG_DATA messages, a bounded number of each."""
        if self._listing is not None:
            self._send_entries()
        if self._transfer is not None and self._transfer.pending:
            self._send_data()

    def _send_entries(self) -> None:
        assert self._listing is not None and self.folder is not None
        reply, numbers, next_id, last_id = self._listing
        for _ in range(ENTRIES_PER_RUN):
            if next_id > last_id:
                self._listing = None
                return
            number = numbers[next_id - 1]
            path = self.folder.file(number)
            try:
                stat = path.stat()
                size, time_utc = stat.st_size, int(stat.st_mtime)
            except OSError:
                size, time_utc = 0, 0  # deleted since the list was asked for
            reply(reply.mav.log_entry_encode(next_id, len(numbers), last_id, time_utc, size))
            next_id += 1
        self._listing = (reply, numbers, next_id, last_id)

    def _send_data(self) -> None:
        t = self._transfer
        assert t is not None
        encode = t.reply.mav.log_data_encode
        for _ in range(DATA_PER_RUN):
            want = min(DATA_BYTES, t.remaining)
            t.file.seek(t.offset)
            data = t.file.read(want) if want else b""
            t.reply(encode(t.log_id, t.offset, len(data), data.ljust(DATA_BYTES, b"\0")))
            self.sent_data += 1
            t.offset += len(data)
            t.remaining -= len(data)
            if len(data) < DATA_BYTES or t.remaining <= 0:
                # The end of the file or of the request: LOG_DATA with fewer than 90 bytes (count 0 at the end of
                # the file) tells the client so, as ArduPilot's does. The file stays open for the next request on
                # the same log (QGC's next bin).
                t.pending = False
                return

    def close(self) -> None:
        self.end_transfer()
