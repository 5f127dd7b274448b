"""The ground station's clock: seconds of the flight it takes part in.

Against a real vehicle that is wall time. Against a SITL sped up X times it is simulated
time: the clock runs X times faster than the wall, so that every timer of the ground station
(the heartbeat period, the link-loss timeout, the command, parameter and mission retries, the
sequencer's deadlines) counts the same seconds as the vehicle's own FS_GCS_TIMEOUT, its fault
durations and its mission. In lockstep (``gcs.lockstep``) the event loop's time is already the
simulated time, and the rate stays 1.

The rate is learned from the vehicle's clock (``time_boot_ms`` of its telemetry, which a SITL
counts in simulated milliseconds): over a window of fresh samples, the vehicle's seconds per
second of the event loop. A rate within ``SNAP`` of 1 is taken as exactly 1 (a real vehicle,
or a SITL at real time), so against a real vehicle the clock is the event loop's monotonic
time itself. With several vehicles the clock follows the fastest one heard lately. The clock
never jumps: a new rate applies from the moment it is learned.

Sans-IO apart from ``sleep``: ``wall`` is the event loop's time (injected), observations come
in with it.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass

FIRST_WINDOW_S = 0.2  # wall seconds of samples before the first estimate ...
WINDOW_S = 2.0  # ... and between later ones
GAP_S = 1.0  # wall seconds without a sample restart the window (a dark period)
STALE_S = 10.0  # a vehicle not heard for this long (wall) no longer sets the rate
SNAP = 0.05  # a rate within 5 % of 1 is real time
# The vehicle's clock this far behind its newest reading is a restart; less is a copy that came
# late over a slower link (a 40 MHz radio's queue holds a few seconds at most).
RESTART_S = 10.0
MIN_RATE, MAX_RATE = 0.05, 1000.0


@dataclass
class _Source:
    """One vehicle's clock against the wall: the window's first sample, the newest one."""

    ref_wall: float
    ref_vehicle_s: float
    last_wall: float
    last_vehicle_s: float
    rate: float | None = None  # measured (unsnapped), once a window has passed


class StationClock:
    """See the module docstring. ``wall()`` is the event loop's time (default: the running
    loop's ``time()``); ``follow_vehicle=False`` keeps the rate at 1 (lockstep, tests)."""

    def __init__(self, wall: Callable[[], float] | None = None, *,
                 follow_vehicle: bool = True) -> None:
        self._wall = wall if wall is not None else (lambda: asyncio.get_running_loop().time())
        self.follow_vehicle = follow_vehicle
        self.rate = 1.0
        self._ref_wall: float | None = None  # set on first use: the loop may not exist yet
        self._ref_now = 0.0
        self._sources: dict[int, _Source] = {}

    # -- reading --

    def wall(self) -> float:
        """The event loop's time (s)."""
        return self._wall()

    def now(self) -> float:
        """Station seconds: simulated seconds against a SITL, wall seconds otherwise."""
        wall = self._wall()
        if self._ref_wall is None:
            self._ref_wall, self._ref_now = wall, wall
        return self._ref_now + (wall - self._ref_wall) * self.rate

    def to_wall_s(self, seconds: float) -> float:
        """How long ``seconds`` of station time last on the wall at the current rate."""
        return seconds / self.rate

    async def sleep(self, seconds: float) -> None:
        """Sleep ``seconds`` of station time."""
        await asyncio.sleep(max(0.0, seconds) / self.rate)

    # -- learning the rate --

    def observe(self, sysid: int, vehicle_s: float) -> None:
        """A vehicle's own clock reading (``time_boot_ms / 1000``), just received."""
        if not self.follow_vehicle or not math.isfinite(vehicle_s):
            return
        wall = self._wall()
        src = self._sources.get(sysid)
        if src is None or vehicle_s + RESTART_S < src.last_vehicle_s or \
                wall - src.last_wall > GAP_S:
            # First sample, a restarted vehicle (its clock went back), or a gap: a new window.
            rate = None if src is None else src.rate
            self._sources[sysid] = _Source(wall, vehicle_s, wall, vehicle_s, rate)
            return
        if vehicle_s <= src.last_vehicle_s:
            return  # a late copy from a slower link: not the vehicle's newest time
        src.last_wall, src.last_vehicle_s = wall, vehicle_s
        span = wall - src.ref_wall
        if span < (FIRST_WINDOW_S if src.rate is None else WINDOW_S):
            return
        measured = (vehicle_s - src.ref_vehicle_s) / span
        src.ref_wall, src.ref_vehicle_s = wall, vehicle_s
        if MIN_RATE < measured < MAX_RATE:
            src.rate = measured
            self._set_rate(self._fastest(wall))

    def vehicle_rate(self, sysid: int) -> float | None:
        """``sysid``'s clock rate against the wall as last measured (snapped), or None."""
        src = self._sources.get(sysid)
        return None if src is None or src.rate is None else _snap(src.rate)

    def _fastest(self, wall: float) -> float:
        rates = [s.rate for s in self._sources.values()
                 if s.rate is not None and wall - s.last_wall <= STALE_S]
        return _snap(max(rates)) if rates else self.rate

    def _set_rate(self, rate: float) -> None:
        if rate == self.rate:
            return
        now = self.now()  # rebase, so the clock is continuous across the change
        self._ref_wall, self._ref_now = self._wall(), now
        self.rate = rate


def _snap(rate: float) -> float:
    return 1.0 if abs(rate - 1.0) <= SNAP else rate
