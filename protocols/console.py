"""The conventions every command line of the project shares.

``amphib-sitl``, ``amphib-gcs``, ``amphib-link`` and ``python -m missions`` all:

- exit 0 on success, 1 when a mission or an operation failed, 2 for a usage mistake or
  invalid input (a plan that does not validate, a file that cannot be read);
- take ``--version``, and ``-v``/``-q`` (repeatable) that set the standard ``logging``
  module's level: WARNING by default, INFO with ``-v``, DEBUG with ``-vv``, ERROR with
  ``-q``, CRITICAL with ``-qq``;
- show progress bars (tqdm) for long transfers only on a terminal, and never when quiet,
  so that a pipe or a log file gets clean lines.
"""

from __future__ import annotations

import argparse
import logging
import sys
from importlib import metadata
from typing import Any, TextIO

__all__ = [
    "EXIT_FAILED",
    "EXIT_OK",
    "EXIT_USAGE",
    "CurrentStderr",
    "Progress",
    "add_standard_options",
    "configure_logging",
    "progress",
    "version",
]

EXIT_OK = 0
EXIT_FAILED = 1  # the mission or the operation failed
EXIT_USAGE = 2  # the command line or its input is wrong

_DISTRIBUTION = "amphib-sitl"
_LEVELS = (logging.CRITICAL, logging.ERROR, logging.WARNING, logging.INFO, logging.DEBUG)

# Whether progress bars may be drawn: set by configure_logging (-q turns them off).
_quiet = False


def version() -> str:
    """The installed distribution's version ("0.1.0"), or "unknown" from a bare checkout."""
    try:
        return metadata.version(_DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "unknown"


def add_standard_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--version``, ``-v/--verbose`` and ``-q/--quiet`` to ``parser``."""
    parser.add_argument("--version", action="version",
                        version=f"{parser.prog} {version()}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-v info, -vv debug)")
    parser.add_argument("-q", "--quiet", action="count", default=0,
                        help="less output: errors only (-q), nothing but failures (-qq); "
                        "no progress bars")


def log_level(verbose: int, quiet: int) -> int:
    """The logging level for ``-v`` given ``verbose`` times and ``-q`` ``quiet`` times."""
    index = 2 + verbose - quiet
    return _LEVELS[max(0, min(index, len(_LEVELS) - 1))]


def configure_logging(args: argparse.Namespace, stream: TextIO | None = None) -> int:
    """Set the root logger from ``args.verbose``/``args.quiet``; return the level set.

    One handler on stderr (or ``stream``), "prog: LEVEL: message" lines; called once per
    ``main`` so a library user's own logging setup is never touched by importing us.
    """
    global _quiet
    verbose = getattr(args, "verbose", 0) or 0
    quiet = getattr(args, "quiet", 0) or 0
    level = log_level(verbose, quiet)
    _quiet = quiet > 0
    root = logging.getLogger()
    for handler in [h for h in root.handlers if getattr(h, "_amphib", False)]:
        root.removeHandler(handler)
    handler = logging.StreamHandler(stream or CurrentStderr())
    handler.setFormatter(logging.Formatter("%(name)s: %(levelname)s: %(message)s"))
    handler._amphib = True  # type: ignore[attr-defined]  # ours, so a second call replaces it
    root.addHandler(handler)
    root.setLevel(level)
    return level


class CurrentStderr:
    """Whatever ``sys.stderr`` is when a record is written, not when ``main`` began: a
    ``main`` called in-process (a test's capture, a notebook) must not leave the root logger
    writing to a stream that has since been replaced or closed."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()


class Progress:
    """A progress bar that is a tqdm bar on a terminal and does nothing elsewhere.

    ``update(n)`` advances by ``n``; ``total`` may be set late (a download learns its count
    from the first reply). Use as a context manager, or call ``close()``.
    """

    def __init__(self, total: int | None, desc: str, unit: str = "item",
                 stream: TextIO | None = None, enabled: bool | None = None) -> None:
        stream = stream or sys.stderr
        if enabled is None:
            enabled = not _quiet and _isatty(stream)
        self.enabled = enabled
        self._bar: Any = None
        if enabled:
            from tqdm import tqdm
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=stream, leave=False,
                             dynamic_ncols=True)

    def set_total(self, total: int) -> None:
        if self._bar is not None and self._bar.total != total:
            self._bar.total = total
            self._bar.refresh()

    def update(self, n: int = 1) -> None:
        if self._bar is not None:
            self._bar.update(n)

    def set_postfix(self, **counts: object) -> None:
        """Figures shown after the bar ("completed=12, failed=1"), on a terminal only."""
        if self._bar is not None:
            self._bar.set_postfix(counts, refresh=False)

    def set_to(self, done: int) -> None:
        """Move the bar to ``done`` (a protocol reports how far it is, not increments)."""
        if self._bar is not None and done > self._bar.n:
            self._bar.update(done - self._bar.n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress(total: int | None, desc: str, unit: str = "item",
             stream: TextIO | None = None) -> Progress:
    """A ``Progress`` for ``total`` units on ``stream`` (stderr), drawn only on a terminal."""
    return Progress(total, desc, unit, stream)


def _isatty(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
