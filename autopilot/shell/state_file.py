"""One JSON document in the instance's state dir, written atomically, read back with a bad file set aside.

Shared by the parameter store (``params.json``) and the mission store (``missions.json``). A write is a temp file in
the same folder, flush + fsync, ``os.replace``, then an fsync of the folder, so a SIGKILL at any instant leaves
either the old or the new complete file, never a torn one. A file that cannot be read is renamed aside
(``NAME.corrupt-N``), never deleted, and the caller gets a one-line warning.
"""

from __future__ import annotations

import json
import os
import pathlib
import tempfile
from typing import Any


class StateFile:
    """The file at ``path`` holding a JSON object whose ``"format"`` is ``file_format``."""

    def __init__(self, path: pathlib.Path, file_format: str, what: str, fallback: str = "using defaults") -> None:
        self.path = pathlib.Path(path)
        self.file_format = file_format
        self.what = what  # how the warnings name the content, e.g. "a parameter file"
        self.fallback = fallback  # what the warnings say happens instead

    def read(self) -> tuple[dict[str, Any] | None, str | None]:
        """(the document, None); (None, None) when there is no file; (None, warning) for a bad file, set aside."""
        self._remove_stale_temps()
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None, None
        except (OSError, UnicodeDecodeError) as exc:
            return None, self.set_aside(f"unreadable ({type(exc).__name__})")
        try:
            doc = json.loads(text)
        except ValueError:
            return None, self.set_aside("not valid JSON")
        if not (isinstance(doc, dict) and doc.get("format") == self.file_format):
            return None, self.set_aside(f"not {self.what}")
        return doc, None

    def write(self, doc: dict[str, Any]) -> None:
        """Write ``doc`` atomically: temp file in the same folder, flush+fsync, ``os.replace``, fsync dir."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=self._temp_prefix(), suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump(doc, f, indent=1)
                f.write("\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise
        self._fsync_dir()

    def set_aside(self, why: str) -> str:
        """Rename the file to the first free ``NAME.corrupt-N``; the one-line warning saying so."""
        n = 1
        while (aside := self.path.with_name(f"{self.path.name}.corrupt-{n}")).exists():
            n += 1
        try:
            os.rename(self.path, aside)
        except OSError as exc:
            return f"{self.path.name} {why}; could not set it aside ({exc}); {self.fallback}"
        return f"{self.path.name} {why}; moved to {aside.name}; {self.fallback}"

    def _temp_prefix(self) -> str:
        return f".{self.path.name}."

    def _remove_stale_temps(self) -> None:
        """Temp files left by a killed writer hold nothing the target lacks; remove them."""
        try:
            for tmp in self.path.parent.glob(f"{self._temp_prefix()}*.tmp"):
                tmp.unlink(missing_ok=True)
        except OSError:
            pass

    def _fsync_dir(self) -> None:
        """Make the rename itself durable (POSIX); best effort where directories cannot be opened."""
        try:
            fd = os.open(self.path.parent, os.O_RDONLY)
        except OSError:
            return
        try:
            os.fsync(fd)
        except OSError:
            pass
        finally:
            os.close(fd)
