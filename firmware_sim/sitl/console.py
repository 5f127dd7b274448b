"""The running SITL's log on stderr: ``amphib-sitl: <line>``, through ``logging``.

A running SITL's log is its output, as ArduPilot's SITL console is: the line naming its
endpoints (which ``firmware_sim.testing`` and users read the vehicle's ports from), the world,
the vehicle's events and refusals, the simulation plane's state. So the ``amphib-sitl`` logger
shows INFO even where ``protocols.console`` leaves the other loggers at WARNING; otherwise it
follows ``-v``/``-q`` as they do: ``-vv`` adds the DEBUG diagnostics (what was claimed, the
state directory, the pacing window), ``-q`` leaves errors only, ``-qq`` nothing but critical
failures. Every line keeps the ``amphib-sitl: `` prefix and no level name, so a script that
read the log before reads the same now.
"""

from __future__ import annotations

import argparse
import logging
from typing import TextIO

from protocols.console import CurrentStderr, log_level

LOGGER = "amphib-sitl"
log = logging.getLogger(LOGGER)


def configure_sitl_log(args: argparse.Namespace, stream: TextIO | None = None) -> int:
    """The ``amphib-sitl`` logger's level from ``-v``/``-q`` (the module docstring) and its
    one handler; returns the level."""
    verbose, quiet = getattr(args, "verbose", 0) or 0, getattr(args, "quiet", 0) or 0
    level = log_level(verbose, quiet)
    if not quiet:
        level = min(level, logging.INFO)
    for handler in list(log.handlers):
        log.removeHandler(handler)
    handler = logging.StreamHandler(stream or CurrentStderr())  # stderr of each line's moment
    handler.setFormatter(logging.Formatter(f"{LOGGER}: %(message)s"))
    log.addHandler(handler)
    log.propagate = False  # its own format, not the root's "name: LEVEL: message"
    log.setLevel(level)
    return level


def info(line: str) -> None:
    """A line of the running log (``Sitl``'s ``log`` callable)."""
    _ensure()
    log.info(line)


def warning(line: str) -> None:
    _ensure()
    log.warning(line)


def debug(line: str) -> None:
    _ensure()
    log.debug(line)


def _ensure() -> None:
    """``run`` called from a program that never configured us (``python -c``, a test)
    logs as ``amphib-sitl`` always has: INFO and up on stderr."""
    if not log.handlers:
        configure_sitl_log(argparse.Namespace())
