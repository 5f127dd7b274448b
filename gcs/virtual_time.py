"""An asyncio event loop on virtual time, for lockstep runs (``gcs.lockstep``) and tests.

``loop.time()`` is a number that moves only when every task is waiting on a timer: it then
jumps to the earliest timer at once, so ``await asyncio.sleep(60)`` costs no wall time and a
flight runs as fast as the CPU allows. Callbacks run in the order asyncio gives them, which
depends on nothing outside the program, so the same program does the same things in the same
order on every run.

Real I/O still works (the selector is polled without blocking), but nothing waits for it: a
socket is read only when something else is ready. Lockstep uses no sockets. A loop where every
task waits and no timer is set can never wake again; ``select`` raises ``VirtualTimeDeadlockError``
instead of hanging.

Why not ``looptime``: it gives each jump of the clock 42 idle loop cycles by default (for
executors and threads, which lockstep does not use), which costs more than the vehicle's own
10 ms step; with that turned off it is still twice the overhead of this class
(``benchmarks/lockstep.py`` measures the loop's share).
"""

from __future__ import annotations

import asyncio
import selectors
from collections.abc import Awaitable, Callable
from typing import TypeVar

T = TypeVar("T")


class VirtualTimeDeadlockError(RuntimeError):
    """Every task is waiting and nothing is scheduled: nothing can ever happen again."""


class _VirtualSelector(selectors.DefaultSelector):
    """Polls the real selector without blocking; a wait becomes a jump of the virtual clock."""

    def __init__(self) -> None:
        super().__init__()
        self.loop: VirtualTimeLoop | None = None

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        # Only the loop's own self-pipe registered (lockstep: no sockets): nothing can come
        # from outside but a call from another thread, which is in the ready queue anyway.
        ready = super().select(0) if len(self.get_map()) > 1 else []
        if ready or timeout == 0:
            return ready
        if timeout is None:
            raise VirtualTimeDeadlockError("every task is waiting and no timer is set")
        assert self.loop is not None
        self.loop.advance(timeout)
        return []


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """A selector event loop whose ``time()`` is virtual (see the module docstring)."""

    def __init__(self, start: float = 0.0) -> None:
        self._virtual_now = float(start)
        selector = _VirtualSelector()
        super().__init__(selector)
        selector.loop = self

    def time(self) -> float:
        return self._virtual_now

    def advance(self, seconds: float) -> None:
        """Move the clock on (only ever forwards)."""
        if seconds > 0.0:
            self._virtual_now += seconds


def run_virtual(main: Callable[[], Awaitable[T]], start: float = 0.0) -> T:
    """``asyncio.run(main())`` on a ``VirtualTimeLoop`` starting at ``start``."""
    with asyncio.Runner(loop_factory=lambda: VirtualTimeLoop(start)) as runner:
        return runner.run(main())  # type: ignore[arg-type]
