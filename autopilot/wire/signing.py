"""MAVLink 2 message signing on the ground-station links (MAVLink spec "Message Signing").

With a key, every outgoing frame is signed, and incoming frames on GCS links must carry a valid signature
with a timestamp newer than the last one seen on their stream; only HEARTBEAT and RADIO_STATUS may come
unsigned. pymavlink checks signatures and timestamps; here all links share one timestamp table, so a packet
captured on one link cannot be replayed on another. The key lives in a 0600 file, is written atomically,
and never reaches the log (SETUP_SIGNING is not written to the tlog).

Key file: 64 hex characters, or 32 raw bytes, or else a passphrase whose SHA-256 is the key (MAVProxy's
``signing setup PASSPHRASE`` derives its key the same way).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import time
from pathlib import Path

from .dialect import MAV

UNSIGNED_OK = {MAV.MAVLINK_MSG_ID_HEARTBEAT, MAV.MAVLINK_MSG_ID_RADIO_STATUS}
EPOCH_2015_S = 1420070400


def now_timestamp() -> int:
    """Signing timestamp: units of 10 µs since 2015-01-01 00:00 UTC."""
    return int((time.time() - EPOCH_2015_S) * 1e5)


def key_from_bytes(data: bytes) -> bytes:
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(data) == 32:
        return bytes(data)
    if not text:
        raise ValueError("signing key file is empty")
    return hashlib.sha256(text).digest()


def load_key(path: Path) -> bytes | None:
    """The key in ``path``, or None when the file does not exist yet (signing off until SETUP_SIGNING)."""
    try:
        return key_from_bytes(Path(path).read_bytes())
    except FileNotFoundError:
        return None


def save_key(path: Path, key: bytes) -> None:
    """Atomically replace the key file, created with mode 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, key.hex().encode("ascii") + b"\n")
        os.fsync(fd)
        os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.close(fd)
        except OSError:
            pass
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class Signing:
    """Applies one key to the outgoing codec and to every link parser."""

    def __init__(self, key_path: Path | None) -> None:
        self.key_path = Path(key_path) if key_path else None
        self.key = load_key(self.key_path) if self.key_path else None
        self.stream_timestamps: dict = {}
        self.rejected = 0

    @property
    def enabled(self) -> bool:
        return self.key is not None

    def apply_outgoing(self, mav) -> None:
        s = mav.signing
        if self.key is None:
            s.secret_key, s.sign_outgoing = None, False
            return
        s.secret_key, s.sign_outgoing, s.link_id = self.key, True, 0
        s.timestamp = max(s.timestamp, now_timestamp())

    def apply_incoming(self, parser) -> None:
        s = parser.signing
        if self.key is None:
            s.secret_key, s.allow_unsigned_callback = None, None
            return
        s.secret_key = self.key
        s.sign_outgoing = False
        s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_OK
        s.stream_timestamps = self.stream_timestamps  # shared: no replay across links
        s.timestamp = max(s.timestamp, now_timestamp())

    def set_key(self, key: bytes | None) -> None:
        """From SETUP_SIGNING: a key of zeros turns signing off (and removes the file)."""
        if key is not None and not any(key):
            key = None
        self.key = key
        self.stream_timestamps.clear()
        if self.key_path:
            if key is None:
                try:
                    self.key_path.unlink()
                except FileNotFoundError:
                    pass
            else:
                save_key(self.key_path, key)
