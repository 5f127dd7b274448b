"""What ``amphib-gcs`` shows while it works: progress bars on a terminal, JSON lines in a pipe.

``StageBars`` turns a ``gcs.vehicle.ProgressCallback`` (stage, done, total) into one tqdm bar
per stage on stderr through ``protocols.console.progress``, so that a bar is drawn only on a
terminal and never with ``-q``. ``JsonLines`` writes one JSON object a line on stdout as
things happen (``fly --json``): each sequencer event, then the summary last.
"""

from __future__ import annotations

import json
import sys
from typing import TYPE_CHECKING, Any, TextIO

from protocols.console import Progress, progress

if TYPE_CHECKING:
    from gcs.sequencer import SequencerEvent

__all__ = ["JsonLines", "StageBars"]


class StageBars:
    """A ``ProgressCallback`` drawing a bar per stage ("mission upload", "mission verify",
    "parameters"): a new stage closes the bar before it. ``close()`` when done."""

    def __init__(self, unit: str = "item") -> None:
        self.unit = unit
        self._stage: str | None = None
        self._bar: Progress | None = None

    def __call__(self, stage: str, done: int, total: int | None) -> None:
        if stage != self._stage or self._bar is None:
            self.close()
            self._stage = stage
            self._bar = progress(total, stage, self.unit)
        if total is not None:
            self._bar.set_total(total)
        self._bar.set_to(done)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        self._bar = None
        self._stage = None


class JsonLines:
    """One JSON object per line on ``stream`` (stdout), flushed at once, so a reader gets each
    event when it happens. Event lines are ``{"type": "event", ...SequencerEvent}``; the last
    line is ``{"type": "summary", ...FlightSummary}``."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream or sys.stdout

    def write(self, kind: str, data: dict[str, Any]) -> None:
        self.stream.write(json.dumps({"type": kind, **data}) + "\n")
        self.stream.flush()

    def event(self, event: SequencerEvent) -> None:
        self.write("event", event.as_dict())

    def summary(self, data: dict[str, Any]) -> None:
        self.write("summary", data)
