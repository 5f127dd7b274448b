"""Testing helpers shipped with the API (as trio ships its memory streams and mock clock):
a manual clock, an in-memory MAVLink link that really encodes and decodes every frame, and a
command line run through its ``main`` in the test's own process.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
from collections import deque
from collections.abc import Callable, Iterable, Sequence

from protocols.base import encode, mavlink


class MockClock:
    """A clock that moves only when told to (seconds)."""

    def __init__(self, start: float = 0.0) -> None:
        self.now = start

    def advance(self, seconds: float) -> float:
        """Move time on by ``seconds`` and return the new time."""
        self.now += seconds
        return self.now


class MemoryLink:
    """One direction-agnostic MAVLink 2 byte pipe between two parties, ``a`` and ``b``.

    ``send_from_a(msgs)`` encodes with a's system/component ids; ``receive_at_b()`` decodes
    what arrived. Frames can be dropped, duplicated or reordered by the test in between via
    ``pending_to_b`` / ``pending_to_a`` (lists of raw frames).
    """

    def __init__(self, a: tuple[int, int] = (255, 190), b: tuple[int, int] = (1, 1)) -> None:
        self._enc_a = mavlink.MAVLink(None, srcSystem=a[0], srcComponent=a[1])
        self._enc_b = mavlink.MAVLink(None, srcSystem=b[0], srcComponent=b[1])
        self._dec_a = mavlink.MAVLink(None)
        self._dec_b = mavlink.MAVLink(None)
        for dec in (self._dec_a, self._dec_b):
            dec.robust_parsing = True
        self.pending_to_b: deque[bytes] = deque()
        self.pending_to_a: deque[bytes] = deque()

    def send_from_a(self, msgs: Iterable[mavlink.MAVLink_message]) -> None:
        for msg in msgs:
            self.pending_to_b.append(encode(msg, self._enc_a))

    def send_from_b(self, msgs: Iterable[mavlink.MAVLink_message]) -> None:
        for msg in msgs:
            self.pending_to_a.append(encode(msg, self._enc_b))

    def receive_at_b(self) -> list[mavlink.MAVLink_message]:
        return self._drain(self.pending_to_b, self._dec_b)

    def receive_at_a(self) -> list[mavlink.MAVLink_message]:
        return self._drain(self.pending_to_a, self._dec_a)

    @staticmethod
    def _drain(queue: deque[bytes], decoder: mavlink.MAVLink) -> list[mavlink.MAVLink_message]:
        out: list[mavlink.MAVLink_message] = []
        while queue:
            for msg in decoder.parse_buffer(queue.popleft()) or []:
                if msg.get_type() != "BAD_DATA":
                    out.append(msg)
        return out


def run_main(main: Callable[[Sequence[str]], int], prog: str, *args: str
             ) -> subprocess.CompletedProcess[str]:
    """``prog ARGS`` through its ``main(argv)`` in this process: its exit code and what it
    wrote on each stream, as ``subprocess.run(..., capture_output=True, text=True)`` gives
    them for the installed command (a table of cases without a process each)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return subprocess.CompletedProcess([prog, *args], code, out.getvalue(), err.getvalue())
