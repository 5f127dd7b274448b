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

Reading is as wary as an upload: whatever is in the files was written by someone. A file that
cannot be read (not UTF-8, not JSON, nested or sized past anything this module writes, a key
twice) or that holds the wrong thing (no version, the wrong type) refuses the start with one
line naming the file and why, as does a saved mission, fence or rally list with any item an
upload would refuse (``load_items``: the same ``item_problem`` and ``fence_problem``, each
field of its type, the items numbered 0, 1, 2, ... in order, at most ``max_items``): nothing of
it is half loaded. A saved parameter value that is not a number is skipped with a line, as
the vehicle skips a value its table refuses (``load_params``).
"""

from __future__ import annotations

import json
import math
import os
import re
import reprlib
import tempfile
import threading
from collections.abc import Callable, Collection
from dataclasses import fields
from pathlib import Path
from typing import Any

from protocols.mission import (
    DEFAULT_FRAMES,
    FENCE,
    FENCE_COMMANDS,
    MISSION,
    RALLY,
    RALLY_COMMANDS,
    MissionItem,
    command_name,
    fence_problem,
    item_problem,
)

PARAMS_FILE = "params.json"
MISSION_FILE = "mission.json"
FENCE_FILE = "fence.json"
RALLY_FILE = "rally.json"
# The MAVLink signing timestamp must never go backwards, across restarts too (mavlink.io):
# kept apart from the parameters and the mission, and not forgotten by --wipe.
SIGNING_FILE = "signing.json"
FORMAT_VERSION = 1
# A state file this module writes is a few hundred kilobytes at most (700 items of a mission);
# a bigger one is not ours, and is refused before it is read into memory.
MAX_FILE_BYTES = 4 * 1024 * 1024
# json nests no deeper than three levels in what we write; Python's parser recurses, so a
# deeper file is refused before it can exhaust the stack.
MAX_NESTING = 32
_FIX = "remove it or use --wipe"
# MISSION_ITEM_INT's integer fields and the ranges their wire types hold.
_INT_RANGES = {"seq": (0, 0xFFFF), "frame": (0, 0xFF), "command": (0, 0xFFFF),
               "current": (0, 0xFF), "autocontinue": (0, 0xFF), "x": (-2**31, 2**31 - 1),
               "y": (-2**31, 2**31 - 1), "mission_type": (0, 0xFF)}
_INT_FIELDS = tuple(_INT_RANGES)
_FLOAT_FIELDS = ("param1", "param2", "param3", "param4", "z")
_ITEM_FIELDS = frozenset(f.name for f in fields(MissionItem))
_KIND = {MISSION: ("item", MISSION_FILE), FENCE: ("fence item", FENCE_FILE),
         RALLY: ("rally point", RALLY_FILE)}
_brief = reprlib.Repr()
_brief.maxstring = _brief.maxother = 40
_brief.maxlist = _brief.maxdict = 4
_brief.maxlevel = 2


class StateDirError(ValueError):
    """The state directory cannot be used, or a file in it is damaged; the message says which."""


class _DuplicateKeyError(ValueError):
    pass


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object, refusing a key given twice (json keeps the last without a word)."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKeyError(f"the key {_brief.repr(key)} is given twice")
        out[key] = value
    return out


# A string (to its closing quote, or to the end if it has none: one pass, no backtracking)
# or a bracket.
_JSON_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"?|[\[\]{}]', re.DOTALL)


def _too_deep(text: str, limit: int) -> bool:
    """A JSON text's arrays and objects nest deeper than ``limit`` (brackets inside strings
    skipped; it stops at the first that does)."""
    depth = 0
    for m in _JSON_TOKEN.finditer(text):
        token = m.group()
        if token in ("[", "{"):
            depth += 1
            if depth > limit:
                return True
        elif token in ("]", "}"):
            depth -= 1
    return False


def _parse(path: Path) -> Any:
    """The JSON document in ``path``; StateDirError (one line) if it cannot be read."""
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise StateDirError(f"{path}: {size} bytes, more than a state file holds "
                                f"({MAX_FILE_BYTES} at most); {_FIX}")
        raw = path.read_bytes()
    except OSError as exc:
        raise StateDirError(f"{path}: cannot be read ({exc.strerror or exc}); {_FIX}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StateDirError(f"{path}: cannot be read (not UTF-8 text: byte {exc.start}); "
                            f"{_FIX}") from None
    if _too_deep(text, MAX_NESTING):
        raise StateDirError(f"{path}: cannot be read (nested more than {MAX_NESTING} deep); "
                            f"{_FIX}")
    try:
        return json.loads(text, object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as exc:
        raise StateDirError(f"{path}: cannot be read (not JSON: {exc.msg} at line {exc.lineno} "
                            f"column {exc.colno}); {_FIX}") from None
    except _DuplicateKeyError as exc:
        raise StateDirError(f"{path}: cannot be read ({exc}); {_FIX}") from None
    except (ValueError, RecursionError):  # Python's 4300-digit limit on integers
        raise StateDirError(f"{path}: cannot be read (a number too long to convert); {_FIX}"
                            ) from None


def _real(value: Any) -> float | None:
    """``value`` as a float if JSON gave a number a float can hold (NaN and inf included)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        return float(value)
    except OverflowError:  # an integer past 1e308
        return None


def _whole(value: Any) -> int | None:
    """``value`` as an int if it is a whole number (5 or 5.0; not true, 5.5, NaN)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    return None


def _row_problem(row: Any, index: int, mission_type: int) -> str | None:
    """Why a saved row is not a MissionItem's fields, or None."""
    if not isinstance(row, dict):
        return f"is {type(row).__name__}, not an object of the item's fields"
    missing = sorted(_ITEM_FIELDS - row.keys())
    if missing:
        return f"has no {', '.join(missing)}"
    extra = sorted(str(k) for k in row.keys() - _ITEM_FIELDS)
    if extra:
        return f"has the unknown field {_brief.repr(extra[0])}"
    for name, (lo, hi) in _INT_RANGES.items():
        value = _whole(row[name])
        if value is None:
            return f"{name} = {_brief.repr(row[name])} is not a whole number"
        if not lo <= value <= hi:
            return f"{name} = {_brief.repr(row[name])} is outside {lo}..{hi}"
    for name in _FLOAT_FIELDS:
        if _real(row[name]) is None:
            return f"{name} = {_brief.repr(row[name])} is not a number"
    if _whole(row["seq"]) != index:
        return (f"has seq {_brief.repr(row['seq'])}: the items are numbered 0, 1, 2, ... in "
                "order")
    if _whole(row["mission_type"]) != mission_type:
        return f"has mission_type {row['mission_type']}, not {mission_type}"
    return None


def _item(row: dict[str, Any]) -> MissionItem:
    """A row ``_row_problem`` passed as the item (floats rounded to float32, as on the wire)."""
    values: dict[str, Any] = {n: _whole(row[n]) for n in _INT_FIELDS}
    values.update({n: _real(row[n]) for n in _FLOAT_FIELDS})
    return MissionItem(**values)


def items_from_rows(path: Path, rows: list[Any], mission_type: int,
                    commands: Collection[int], max_items: int) -> list[MissionItem]:
    """A saved list checked as an upload of it would be (module docstring); StateDirError
    naming the file, the item and why for the first one that is not."""
    kind, _ = _KIND[mission_type]
    if len(rows) > max_items:
        raise StateDirError(f"{path}: {len(rows)} {kind}s, more than the vehicle stores "
                            f"({max_items}); {_FIX}")
    allowed = {FENCE: FENCE_COMMANDS, RALLY: RALLY_COMMANDS}.get(mission_type, commands)
    items: list[MissionItem] = []
    for i, row in enumerate(rows):
        why = _row_problem(row, i, mission_type)
        if why is None:
            item = _item(row)
            problem = item_problem(item, allowed, DEFAULT_FRAMES, len(rows))
            if problem is None:
                items.append(item)
                continue
            why = f"{command_name(item.command)}: {problem.reason}"
        raise StateDirError(f"{path}: {kind} {i} {why}; {_FIX}")
    broken = fence_problem(items) if mission_type == FENCE else None
    if broken is not None:
        raise StateDirError(f"{path}: {broken}; {_FIX}")
    return items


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
        doc = _parse(path)
        version = doc.get("version") if isinstance(doc, dict) else None
        if not isinstance(doc, dict) or isinstance(version, bool) or \
                version != FORMAT_VERSION or not isinstance(doc.get("data"), kind):
            raise StateDirError(f"{path}: not a version-{FORMAT_VERSION} state file; {_FIX}")
        return doc["data"]

    def load_params(self, skipped: list[str] | None = None) -> dict[str, float]:
        """Saved parameter values ({} when none were saved). A value that is not a number is
        left out, with a line for ``skipped``."""
        data = self._load(PARAMS_FILE, dict) or {}
        values: dict[str, float] = {}
        for name, value in data.items():
            number = _real(value)
            if number is None:
                if skipped is not None:
                    skipped.append(f"saved parameter {_brief.repr(name)} ignored: "
                                   f"{_brief.repr(value)} is not a number")
                continue
            values[name] = number
        return values

    def load_items(self, mission_type: int, commands: Collection[int],
                   max_items: int) -> list[MissionItem]:
        """The saved mission (MISSION, checked against ``commands``), fence or rally list, each
        item as an upload would check it; [] when none was saved (module docstring)."""
        name = _KIND[mission_type][1]
        rows = self._load(name, list) or []
        return items_from_rows(self.root / name, rows, mission_type, commands, max_items)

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
