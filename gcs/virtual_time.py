"""An asyncio event loop on virtual time, for lockstep runs (``gcs.lockstep``) and tests.

``loop.time()`` is a number that moves only when every task is waiting on a timer: it then
jumps to the earliest timer at once, so ``await asyncio.sleep(60)`` costs no wall time and a
flight runs as fast as the CPU allows. Callbacks run in the order asyncio gives them, which
depends on nothing outside the program, so the same program does the same things in the same
order on every run.

Real I/O still works (the selector is polled without blocking), but nothing waits for it: a
socket is read only when something else is ready. Lockstep uses no sockets. A loop where every
task waits and no timer is set can never wake again; ``select`` raises
``VirtualTimeDeadlockError`` instead of hanging.

``every(period_s, tick)`` attaches a clocked process (lockstep's vehicle): ``tick()`` is called
at every multiple of ``period_s`` of virtual time, when the loop reaches that instant with
nothing earlier left to run, before the timers due at that instant. It costs one call per
period, not a task, a future and a timer; an exception it raises ends the loop's run.

Why not ``looptime``: it gives each jump of the clock 42 idle loop cycles by default (for
executors and threads, which lockstep does not use), which costs more than the vehicle's own
10 ms step; with that turned off it is still twice the overhead of this class, measured on a
task sleeping 10 ms at a time beside a 20 ms ticker (14 against 28 µs a period).
"""

from __future__ import annotations

import asyncio
import math
import selectors
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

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
        loop = self.loop
        assert loop is not None
        if loop._tick is not None and (timeout is None or
                                       loop._next_tick <= loop._virtual_now + timeout):
            loop._run_tick()
            return []
        if timeout is None:
            raise VirtualTimeDeadlockError("every task is waiting and no timer is set")
        loop.advance(timeout)
        return []


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """A selector event loop whose ``time()`` is virtual (see the module docstring)."""

    def __init__(self, start: float = 0.0) -> None:
        self._virtual_now = float(start)
        self._tick: Callable[[], None] | None = None
        self._period = 0.0
        self._ticks = 0
        self._next_tick = math.inf
        selector = _VirtualSelector()
        super().__init__(selector)
        selector.loop = self

    def time(self) -> float:
        return self._virtual_now

    def every(self, period_s: float | None, tick: Callable[[], None] | None = None) -> None:
        """Call ``tick()`` at every later multiple of ``period_s`` (see the module docstring);
        ``every(None)`` detaches it."""
        if period_s is None or tick is None:
            self._tick, self._next_tick = None, math.inf
            return
        if not period_s > 0.0:
            raise ValueError(f"a tick period must be > 0 s, got {period_s!r}")
        self._tick, self._period = tick, float(period_s)
        self._ticks = math.floor(self._virtual_now / period_s + 1e-9)
        self._next_tick = (self._ticks + 1) * self._period

    def _run_tick(self) -> None:
        self._ticks += 1
        self._virtual_now = max(self._virtual_now, self._next_tick)
        self._next_tick = (self._ticks + 1) * self._period
        tick = self._tick
        assert tick is not None
        try:
            tick()
        except BaseException:
            self.every(None)  # the run ends; the loop's clean-up must not tick again
            raise

    def advance(self, seconds: float) -> None:
        """Move the clock on (only ever forwards)."""
        if seconds > 0.0:
            self._virtual_now += seconds


def run_virtual(main: Callable[[], Coroutine[Any, Any, T]], start: float = 0.0) -> T:
    """``asyncio.run(main())`` on a ``VirtualTimeLoop`` starting at ``start``."""
    with asyncio.Runner(loop_factory=lambda: VirtualTimeLoop(start)) as runner:
        return runner.run(main())
