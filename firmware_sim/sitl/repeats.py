"""A gate for refusals that have no ACK to travel in: SET_POSITION_TARGET_* is answered only by
a STATUSTEXT, and a client streaming a bad setpoint at 50 Hz must hear why, not be flooded.

Each key (a message type and its sender) may speak once per interval of the sender's own time;
what falls inside the interval is counted, so the log line of the next one that gets through
can say how many were held back. Pure: time comes in as ``now`` (s).
"""

from __future__ import annotations

from collections.abc import Hashable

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
