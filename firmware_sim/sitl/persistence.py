"""The vehicle's state directory: parameters and the mission survive a restart.

Every write is atomic: a temporary file in the same directory, flushed and fsynced, then
renamed over the old one, and the directory fsynced, so a crash leaves the old file or the new
one, never half of either.

The writes happen on a thread of their own, as a flight controller's storage is written by
its I/O thread and never by its main loop: an fsync can take a second on a busy disk, and a
vehicle that stops flying and answering for that second loses its links (a mission upload's
MISSION_ACK would wait on the disk). A save queues the newest contents of its file, a later
save of the same file replaces a queued one, ``flush`` waits for the disk and ``close`` flushes
and stops the thread. A failed write is kept for ``take_errors``, not raised.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

PARAMS_FILE = "params.json"
MISSION_FILE = "mission.json"
FENCE_FILE = "fence.json"
RALLY_FILE = "rally.json"
# The MAVLink signing timestamp must never go backwards, across restarts too (mavlink.io):
# kept apart from the parameters and the mission, and not forgotten by --wipe.
SIGNING_FILE = "signing.json"
FORMAT_VERSION = 1


class StateDirError(ValueError):
    """The state directory cannot be used, or a file in it is damaged; the message says which."""


def atomic_write_json(path: Path, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` atomically (temp file, fsync, rename, dir fsync)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=1, sort_keys=True)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


class StateDir:
    """Parameters (name -> value) and the mission (a list of item dicts) under ``root``.

    ``write`` is how one file is written (None: ``atomic_write_json``, looked up when the
    directory opens, so that a test can put a slow or failing disk in its place)."""

    def __init__(self, root: Path, wipe: bool = False,
                 write: Callable[[Path, Any], None] | None = None) -> None:
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise StateDirError(f"--state-dir {self.root}: exists and is not a directory")
        if wipe and self.root.exists():
            for name in (PARAMS_FILE, MISSION_FILE, FENCE_FILE, RALLY_FILE):
                (self.root / name).unlink(missing_ok=True)
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            probe = self.root / ".write-test"
            probe.write_text("ok")
            probe.unlink()
        except OSError as exc:
            raise StateDirError(f"--state-dir {self.root}: cannot write there ({exc.strerror})"
                                ) from None
        self._write = write or atomic_write_json
        self._pending: dict[str, Any] = {}  # file name -> the document to write, oldest first
        self._writing = False
        self._closed = False
        self._errors: list[str] = []
        self._changed = threading.Condition()
        self._writer: threading.Thread | None = None

    def _load(self, name: str, kind: type) -> Any:
        path = self.root / name
        if not path.exists():
            return None
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise StateDirError(f"{path}: cannot be read ({exc}); remove it or use --wipe"
                                ) from None
        if not isinstance(doc, dict) or doc.get("version") != FORMAT_VERSION or not isinstance(
                doc.get("data"), kind):
            raise StateDirError(f"{path}: not a version-{FORMAT_VERSION} state file; remove it "
                                "or use --wipe")
        return doc["data"]

    def load_params(self) -> dict[str, float]:
        """Saved parameter values ({} when none were saved)."""
        data = self._load(PARAMS_FILE, dict) or {}
        return {str(k): float(v) for k, v in data.items()}

    def save_params(self, values: dict[str, float]) -> None:
        """Queue ``values`` (which the caller no longer changes) for ``params.json``."""
        self._queue(PARAMS_FILE, values)

    def load_mission(self) -> list[dict[str, Any]]:
        """The saved mission items ([] when none)."""
        return self._load(MISSION_FILE, list) or []

    def save_mission(self, items: list[dict[str, Any]]) -> None:
        """Queue ``items`` (which the caller no longer changes) for ``mission.json``."""
        self._queue(MISSION_FILE, items)

    def load_fence(self) -> list[dict[str, Any]]:
        """The saved fence items ([] when none)."""
        return self._load(FENCE_FILE, list) or []

    def save_fence(self, items: list[dict[str, Any]]) -> None:
        self._queue(FENCE_FILE, items)

    def load_rally(self) -> list[dict[str, Any]]:
        """The saved rally points ([] when none)."""
        return self._load(RALLY_FILE, list) or []

    def save_rally(self, items: list[dict[str, Any]]) -> None:
        self._queue(RALLY_FILE, items)

    def load_signing_timestamp(self) -> int:
        """The saved signing timestamp (0 when none): the vehicle starts at least there.
        ``--wipe`` keeps the file, so a damaged one must be removed by hand."""
        path = self.root / SIGNING_FILE
        try:
            data = self._load(SIGNING_FILE, dict) or {}
        except StateDirError:
            data = {"timestamp": None}
        stamp = data.get("timestamp", 0)
        if not isinstance(stamp, int) or isinstance(stamp, bool) or stamp < 0:
            raise StateDirError(f"{path}: not a saved signing timestamp; remove it (signing "
                                "then starts from the clock)")
        return stamp

    def save_signing_timestamp(self, timestamp: int) -> None:
        """Queue the signing timestamp the vehicle will not have passed before the next save."""
        self._queue(SIGNING_FILE, {"timestamp": int(timestamp)})

    def take_errors(self) -> list[str]:
        """The writes that failed since the last call, one line each (what and why)."""
        with self._changed:
            errors, self._errors = self._errors, []
        return errors

    def flush(self, timeout_s: float | None = None) -> bool:
        """Wait until every queued save is on disk (False: still writing after ``timeout_s``)."""
        with self._changed:
            return self._changed.wait_for(lambda: not self._pending and not self._writing,
                                          timeout_s)

    def close(self) -> None:
        """Write what is queued, then stop the writer; later saves are refused."""
        with self._changed:
            self._closed = True
            self._changed.notify_all()
        if self._writer is not None:
            self._writer.join()

    def _queue(self, name: str, data: Any) -> None:
        with self._changed:
            if self._closed:
                raise RuntimeError(f"{self.root}: saved to after close()")
            self._pending.pop(name, None)  # the newest contents, in the order they came
            self._pending[name] = {"version": FORMAT_VERSION, "data": data}
            if self._writer is None:
                self._writer = threading.Thread(target=self._write_queued, daemon=True,
                                                name=f"state dir {self.root}")
                self._writer.start()
            self._changed.notify_all()

    def _write_queued(self) -> None:
        while True:
            with self._changed:
                self._changed.wait_for(lambda: self._pending or self._closed)
                if not self._pending:
                    return
                name = next(iter(self._pending))
                doc = self._pending.pop(name)
                self._writing = True
            try:
                self._write(self.root / name, doc)
            except OSError as exc:
                with self._changed:
                    self._errors.append(f"{self.root / name}: not saved ({exc.strerror or exc})")
            finally:
                with self._changed:
                    self._writing = False
                    self._changed.notify_all()
