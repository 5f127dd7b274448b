"""A gate for refusals that have no ACK to travel in: SET_POSITION_TARGET_* is answered only by
a STATUSTEXT, and a client streaming a bad setpoint at 50 Hz must hear why, not be flooded.

Each key (a message type and its sender) may speak once per interval of the sender's own time;
what falls inside the interval is counted, so the log line of the next one that gets through
can say how many were held back. Pure: time comes in as ``now`` (s).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable

REPEAT_INTERVAL_S = 1.0  # a refusal per message type and sender, at most once a second
MAX_KEYS = 64  # bounded: a hostile stream of made-up senders cannot grow it


class RepeatGate:
    """``admit(key, now, interval_s)``: whether a text for ``key`` may go out now; held back,
    it is counted (``take_held(key)``) until the next one goes out."""

    def __init__(self) -> None:
        self._last: dict[Hashable, float] = {}
        self._held: dict[Hashable, int] = {}

    def admit(self, key: Hashable, now: float, interval_s: float = REPEAT_INTERVAL_S) -> bool:
        last = self._last.get(key)
        if last is not None and now - last < interval_s:
            self._held[key] = self._held.get(key, 0) + 1
            return False
        if key not in self._last and len(self._last) >= MAX_KEYS:
            oldest = next(iter(self._last))
            self._last.pop(oldest)
            self._held.pop(oldest, None)
        self._last.pop(key, None)
        self._last[key] = now  # re-inserted: the dict stays in order of last use
        return True

    def take_held(self, key: Hashable) -> int:
        """How many texts for ``key`` were held back since the last one that went out (and
        start counting again)."""
        return self._held.pop(key, 0)


MAX_LINES_PER_INTERVAL = 5  # refusal lines per interval across every sender


class LineBudget:
    """Log lines about refusals at a bounded rate, so a flood costs a few lines a second of
    stderr, not one per frame: per key (a sender) the first line, then at most one per
    interval carrying the count held back (``RepeatGate``); across all keys at most
    ``max_lines`` per interval (a flood from made-up senders has a new key per frame), the
    rest summed up in one line when the interval is over."""

    def __init__(self, log: Callable[[str], None],
                 max_lines: int = MAX_LINES_PER_INTERVAL) -> None:
        self.log = log
        self.max_lines = max_lines
        self._gate = RepeatGate()
        self._window_start = -math.inf
        self._lines = 0
        self._dropped = 0
        self.dropped_total = 0

    def line(self, key: Hashable, text: str, now: float,
             interval_s: float = REPEAT_INTERVAL_S) -> bool:
        """Log ``text`` for ``key`` if its turn has come; True if it was logged (a caller may
        then also tell the sender, e.g. in a STATUSTEXT)."""
        self.flush(now, interval_s)
        if not self._gate.admit(key, now, interval_s):
            return False
        held = self._gate.take_held(key)
        if self._lines >= self.max_lines:
            self._dropped += 1 + held
            return False
        self._lines += 1
        self.log(text + (f" ({held} more held back)" if held else ""))
        return True

    def flush(self, now: float, interval_s: float = REPEAT_INTERVAL_S) -> None:
        """End the interval if it is over: the summary line of what was not logged."""
        if now - self._window_start < interval_s:
            return
        if self._dropped:
            self.log(f"{self._dropped} more refusals in {now - self._window_start:.1f} s "
                     "not logged one by one")
            self.dropped_total += self._dropped
        self._window_start, self._lines, self._dropped = now, 0, 0
