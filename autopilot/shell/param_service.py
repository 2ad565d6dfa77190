"""The MAVLink parameter microservice over :mod:`autopilot.core.params`, plus per-instance persistence.

Spec: https://mavlink.io/en/services/parameter.html ("Parameter Protocol"); section names below refer to it.
Socket-free on purpose: :class:`ParamService` only *builds* messages with a pymavlink ``MAVLink`` object and
hands them to the ``reply``/``broadcast`` callables it is given, so unit tests drive it over in-memory
buffers. All values travel as MAV_PARAM_TYPE_REAL32 (integer table entries too), as DESIGN.md section 5 says, but
under the PX4 identity: its names, types and byte-wise INT32 (:mod:`.param_names`).
"""

from __future__ import annotations

import math
import pathlib
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..core.params import PARAM_INDEX, SPECS, ParamSet, as_real32
from ..wire.param_file import PARAM_FILE_FORMAT, document_values, param_document
from .identity import DEFAULT_IDENTITY
from .param_names import ParamNames
from .state_file import StateFile

MAV_COMP_ID_ALL = 0
MAV_SEVERITY_ERROR = 3
MAV_SEVERITY_WARNING = 4
_PARAM_ID_LEN = 16  # PARAM_* param_id: char[16], NUL-terminated only when shorter than 16
_PARAM_MESSAGES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "PARAM_VALUE"})

Reply = Callable[[Any], None]


# --------------------------------------------------------------------------------------------- persistence


class ParamStore:
    """Per-instance persistence of parameter values (one JSON file).

    The file holds only values that differ from the table defaults (the caller decides what to hand over;
    :class:`ParamService` hands over non-defaults), so a changed default in a new release takes effect for
    instances that never touched it, as PX4 does. Writes are atomic (:class:`~.state_file.StateFile`): a SIGKILL
    at any instant leaves either the old or the new complete file, never a torn one.
    """

    def __init__(self, path: pathlib.Path) -> None:
        self.path = pathlib.Path(path)
        self._file = StateFile(self.path, PARAM_FILE_FORMAT, "a parameter file")
        self._cond = threading.Condition()
        self._pending: dict[str, float] | None = None
        self._handed_seq = 0  # snapshots handed over by save_async
        self._done_seq = 0  # newest handed-over snapshot the writer has finished with
        self._error: str | None = None  # last writer failure, until taken
        self._thread: threading.Thread | None = None
        self._stop = False

    # -- synchronous ------------------------------------------------------------------------------------

    def load(self) -> tuple[dict[str, float], str | None]:
        """(valid values, one-line warning or None). A bad file is renamed aside, never deleted."""
        doc, warning = self._file.read()
        if doc is None:
            return {}, warning
        stored_values = document_values(doc)
        if stored_values is None:
            return {}, self._file.set_aside("not a parameter file")
        values, dropped = {}, []
        checker = ParamSet()  # defaults; used only for the table's validation rules
        for name, value in stored_values.items():
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            ok, _, stored = checker.check(name, value) if ok else (False, "", 0.0)
            if ok:
                values[name] = stored
            else:
                dropped.append(str(name)[:_PARAM_ID_LEN])
        warning = None
        if dropped:
            warning = f"{self.path.name}: dropped invalid or unknown {', '.join(sorted(dropped))}"
        return values, warning

    def save(self, values: dict[str, float]) -> None:
        """Write ``values`` atomically (see :class:`~.state_file.StateFile`)."""
        self._file.write(param_document(values))

    # -- background writer ------------------------------------------------------------------------------

    def start_writer(self) -> None:
        """Start the writer thread (idempotent). ``save_async`` starts it too if needed."""
        with self._cond:
            if self._thread is not None and self._thread.is_alive():
                return
            self._stop = False
            self._thread = threading.Thread(
                target=self._writer_loop, name=f"param-writer-{self.path.name}", daemon=True
            )
            self._thread.start()

    def save_async(self, values: dict[str, float]) -> None:
        """Hand over the newest snapshot and return at once; bursts coalesce into one write."""
        snapshot = dict(values)
        if self._thread is None or not self._thread.is_alive():
            self.start_writer()
        with self._cond:
            self._pending = snapshot
            self._handed_seq += 1
            self._cond.notify_all()

    def flush(self, timeout_s: float = 1.0) -> bool:
        """Wait until everything handed over is on disk. False on timeout or if the last write failed."""
        with self._cond:
            target = self._handed_seq
            done = self._cond.wait_for(lambda: self._done_seq >= target, timeout=timeout_s)
            return done and self._error is None

    def close(self, timeout_s: float = 2.0) -> bool:
        """Flush, then stop the writer thread. Returns what :meth:`flush` returned."""
        flushed = self.flush(timeout_s) if self._thread is not None else True
        with self._cond:
            self._stop = True
            self._cond.notify_all()
            thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout_s)
        return flushed

    def take_error(self) -> str | None:
        """The last background write failure (once), so the owner can report it on its own thread."""
        if self._error is None:  # most calls (50 a second): no lock for nothing to take
            return None
        with self._cond:
            error, self._error = self._error, None
            return error

    def _writer_loop(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending is not None or self._stop)
                if self._pending is None:
                    return  # stopping, nothing left to write
                snapshot, seq, self._pending = self._pending, self._handed_seq, None
            error = None
            try:
                self.save(snapshot)
            except Exception as exc:  # keep the thread alive; the next change retries
                error = f"saving {self.path.name} failed: {exc}"
            with self._cond:
                self._done_seq = seq
                self._error = error or self._error
                self._cond.notify_all()


def load_into(params: ParamSet, store: ParamStore) -> list[str]:
    """Apply the stored values to ``params``; returns warnings (for STATUSTEXT and the log)."""
    values, warning = store.load()
    warnings = [warning] if warning else []
    for name, value in values.items():
        ok, reason = params.set(name, value)
        if not ok:
            warnings.append(f"stored {reason}")
    return warnings


def non_default_values(params: ParamSet) -> dict[str, float]:
    """What the store keeps: values that differ from the table default (as the wire would carry it)."""
    return {
        name: value
        for name, value in params.items()
        if value != SPECS[name].default and value != as_real32(SPECS[name].default)
    }


# --------------------------------------------------------------------------------------------- protocol


@dataclass
class _Download:
    """An outstanding PARAM_REQUEST_LIST: the next index to send and where to send it."""

    reply: Reply
    next_index: int = 0


class ParamService:
    """Serves :class:`ParamSet` over PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET / PARAM_VALUE."""

    def __init__(
        self,
        params: ParamSet,
        mav: Any,
        store: ParamStore | None = None,
        can_write: Callable[[str, float], tuple[bool, str]] | None = None,
        on_text: Callable[[int, str], None] | None = None,
        names: ParamNames | None = None,
        broadcast: Reply | None = None,
    ) -> None:
        self.params = params
        self.names = names or ParamNames(DEFAULT_IDENTITY)  # what ground stations see (the identity's)
        self._mav = mav
        self._store = store
        self._broadcast = broadcast  # to every ground station: a value the vehicle saved itself
        self._can_write = can_write
        self._on_text = on_text or (lambda severity, text: None)
        self._downloads: dict[tuple[int, int], _Download] = {}  # keyed by requester (sysid, compid)

    # -- entry points -----------------------------------------------------------------------------------

    def handle(self, msg: Any, reply: Reply, broadcast: Reply) -> bool:
        """Dispatch one received message. True if it belongs to the parameter protocol (even if ignored)."""
        try:
            kind = msg.get_type()
        except Exception:
            return False
        if kind not in _PARAM_MESSAGES:
            return False
        if kind == "PARAM_VALUE" or not self._addressed_to_us(msg):
            return True  # another component's value, or a request for someone else: not ours to answer
        if kind == "PARAM_REQUEST_LIST":
            self._downloads[_requester(msg)] = _Download(reply)  # a repeated request restarts the download
        elif kind == "PARAM_REQUEST_READ":
            self._handle_read(msg, reply)
        else:
            self._handle_set(msg, reply, broadcast)
        return True

    def poll(self, max_msgs: int = 50) -> None:
        """Send up to ``max_msgs`` PARAM_VALUEs of outstanding downloads, round-robin across requesters.

        Paced so a full list does not burst onto a slow link ("Read All Parameters": the GCS re-requests
        anything it missed by index, so pacing costs nothing but time). Values are read at send time, so
        a download that overlaps a PARAM_SET carries the current value.
        """
        if self._store is not None and (error := self._store.take_error()):
            self._on_text(MAV_SEVERITY_ERROR, error)
        if saved := self.params.drain_saved():
            self._vehicle_saved(saved)
        budget = max(0, int(max_msgs))
        while budget > 0 and self._downloads:
            for key in list(self._downloads):
                if budget == 0:
                    break
                download = self._downloads[key]
                download.reply(self._value_msg(download.next_index))
                budget -= 1
                download.next_index += 1
                if download.next_index >= self.names.count:
                    del self._downloads[key]

    @property
    def downloads_pending(self) -> int:
        """Number of PARAM_REQUEST_LIST downloads still being sent."""
        return len(self._downloads)

    def _vehicle_saved(self, names: list[str]) -> None:
        """Values the vehicle set and saved itself (``ParamSet.save``: the learnt MOT_THST_HOVER at disarm): persisted
        as a PARAM_SET's are and announced to every ground station, as ArduPilot's ``AP_Param::save`` sends the
        PARAM_VALUE once the value is stored."""
        if self._store is not None:
            self._store.save_async(non_default_values(self.params))
        if self._broadcast is not None:
            for name in names:
                self._broadcast(self._value_msg(PARAM_INDEX[name]))

    # -- messages ---------------------------------------------------------------------------------------

    def _handle_read(self, msg: Any, reply: Reply) -> None:
        """ "Read Single Parameter": index -1 means by name, else by index (name ignored). Unknown: no reply."""
        index = _as_int(getattr(msg, "param_index", None))
        if index == -1:
            name = _param_name(msg)
            index = self.names.index.get(name)
            if index is None:
                self._on_text(MAV_SEVERITY_WARNING, f"param read: unknown {name!r}")
                return
        elif index is None or not (0 <= index < self.names.count):
            self._on_text(MAV_SEVERITY_WARNING, f"param read: no index {index}")
            return
        reply(self._value_msg(index))

    def _handle_set(self, msg: Any, reply: Reply, broadcast: Reply) -> None:
        """ "Write Parameters": an accepted value is broadcast to all GCSs; a refusal echoes the old value.

        The echo lets the setter stop retrying and see the value did not change; the STATUSTEXT says why.
        param_type is not consulted: each parameter has its own type (:mod:`.param_names`), and the value field is
        read as that type.
        """
        name = _param_name(msg)
        index = self.names.index.get(name)
        if index is None:
            self._on_text(MAV_SEVERITY_WARNING, f"param set: unknown {name!r}")
            return
        value, why = self.names.decode(index, getattr(msg, "param_value", None))
        name = self.names.core_name(index)
        ok, reason, stored = self.params.check(name, value) if not why else (False, why, 0.0)
        if ok and self._can_write is not None:
            ok, reason = self._can_write(name, stored)
            reason = reason if ok or reason else f"{name}: not writable now"
        if not ok:
            self._on_text(MAV_SEVERITY_WARNING, f"refused: {reason}")
            reply(self._value_msg(index))
            return
        version = self.params.version
        self.params.set(name, stored)
        if self._store is not None and self.params.version != version:
            self._store.save_async(non_default_values(self.params))
        broadcast(self._value_msg(index))

    def _value_msg(self, index: int) -> Any:
        names = self.names
        return self._mav.param_value_encode(
            names.names[index].encode("ascii"), names.encode(index, self.params), names.types[index], names.count, index
        )

    def _addressed_to_us(self, msg: Any) -> bool:
        """Targets: our sysid or 0 (broadcast); our compid or MAV_COMP_ID_ALL (0)."""
        system = _as_int(getattr(msg, "target_system", None))
        component = _as_int(getattr(msg, "target_component", None))
        return system in (0, self._mav.srcSystem) and component in (MAV_COMP_ID_ALL, self._mav.srcComponent)


# --------------------------------------------------------------------------------------------- decoding


def _param_name(msg: Any) -> str:
    """param_id as text: up to 16 chars, NUL-padded or not; bytes or str (pymavlink versions differ)."""
    raw = getattr(msg, "param_id", "")
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    elif not isinstance(raw, str):
        return ""
    return raw.split("\x00", 1)[0][:_PARAM_ID_LEN]


def _as_int(value: Any) -> int | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    return None


def _requester(msg: Any) -> tuple[int, int]:
    try:
        return int(msg.get_srcSystem()), int(msg.get_srcComponent())
    except Exception:
        return -1, -1
