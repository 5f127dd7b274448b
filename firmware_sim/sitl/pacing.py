"""Pacing simulated time against the wall clock at a speedup, and saying when it slips.

Sans-IO: the caller passes wall-clock readings in and sleeps for what ``wait_s`` returns.

What counts as slow. The achieved speedup is measured over windows of ``window_s`` wall
seconds, each on its own (the simulated seconds it advanced over the wall seconds it took), so
a slow minute after an hour on time is seen as the minute's rate, not the hour's average. A
window is slow when the simulation is behind its schedule by more than ``tolerance_s`` of wall
time *and* achieved less than ``SLOW_FRACTION`` of the speedup asked: a simulation catching up
after one stall (running flat out, faster than asked) is behind but not slow, and one within a
few percent of the speedup is on time however the rounding prints it. A slow window is
reported once (a ``Lag``) and the schedule restarts from there, so the simulation does not
sprint to make up the time it lost, and one stall is not reported forever.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: A window is slow below this share of the speedup asked (95 %: "2.9x of 3x" is slow,
#: "2.97x of 3x" is the scheduler's jitter).
SLOW_FRACTION = 0.95


@dataclass(frozen=True)
class Lag:
    """The simulation could not keep up over the last window: ``achieved_speedup`` simulated
    seconds per wall second over ``window_s`` wall seconds, ``behind_s`` simulated seconds
    behind its schedule at the end of it."""

    behind_s: float
    achieved_speedup: float
    window_s: float

    def message(self, speedup: float) -> str:
        """The STATUSTEXT (at most 50 characters): "SITL slow: 2.4x of 3x (last 10 s)"."""
        return (f"SITL slow: {self.achieved_speedup:.3g}x of {speedup:g}x "
                f"(last {self.window_s:.0f} s)")


class Pacer:
    """Keeps sim time = speedup × (wall time since start). ``speedup`` inf runs flat out."""

    def __init__(self, speedup: float, wall_start: float, window_s: float = 10.0,
                 tolerance_s: float = 0.5) -> None:
        if not speedup > 0.0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        if not window_s > 0.0:
            raise ValueError(f"window_s must be > 0, got {window_s}")
        self.speedup = speedup
        self._wall0 = wall_start
        self._sim0 = 0.0
        self.window_s = window_s
        self._tolerance_s = tolerance_s
        self._window_wall = wall_start
        self._window_sim = 0.0

    def wait_s(self, sim_time_s: float, wall_now: float) -> float:
        """Wall seconds to sleep before simulating past ``sim_time_s`` (0 if behind)."""
        if math.isinf(self.speedup):
            return 0.0
        target_wall = self._wall0 + (sim_time_s - self._sim0) / self.speedup
        return max(0.0, target_wall - wall_now)

    def behind_s(self, sim_time_s: float, wall_now: float) -> float:
        """Simulated seconds behind the schedule (negative: ahead, waiting)."""
        return (wall_now - self._wall0) * self.speedup - (sim_time_s - self._sim0)

    def check(self, sim_time_s: float, wall_now: float) -> Lag | None:
        """At the end of each window: a ``Lag`` when it was slow (module docstring), else
        None; None between window ends."""
        if math.isinf(self.speedup):
            return None
        span_wall = wall_now - self._window_wall
        if span_wall < self.window_s:
            return None
        achieved = (sim_time_s - self._window_sim) / span_wall
        self._window_wall, self._window_sim = wall_now, sim_time_s
        behind = self.behind_s(sim_time_s, wall_now)
        if behind <= self._tolerance_s * self.speedup or \
                achieved >= SLOW_FRACTION * self.speedup:
            return None
        self._wall0, self._sim0 = wall_now, sim_time_s  # no sprint to make up the loss
        return Lag(behind_s=behind, achieved_speedup=achieved, window_s=span_wall)
