"""The station clock: wall time against a real vehicle, the vehicle's simulated time against a
sped-up SITL, learned from its time_boot_ms; continuous across rate changes."""

from __future__ import annotations

import asyncio

import pytest

from gcs.clock import StationClock
from gcs.virtual_time import VirtualTimeDeadlockError, VirtualTimeLoop, run_virtual


class Wall:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def feed(clock: StationClock, wall: Wall, sysid: int, vehicle_s: float, rate: float,
         seconds: float, hz: float = 10.0) -> float:
    """``seconds`` of wall time of a vehicle clock running ``rate`` times the wall."""
    for _ in range(round(seconds * hz)):
        wall.t += 1.0 / hz
        vehicle_s += rate / hz
        clock.observe(sysid, vehicle_s)
    return vehicle_s


def test_a_real_vehicle_is_wall_time_exactly() -> None:
    wall = Wall()
    clock = StationClock(wall)
    assert clock.now() == 100.0
    feed(clock, wall, 1, 5.0, 1.02, 10.0)  # a real clock's drift and jitter: within SNAP
    assert clock.rate == 1.0 and clock.now() == pytest.approx(wall.t)


def test_a_sped_up_sitl_sets_the_rate_and_the_clock_never_jumps() -> None:
    wall = Wall()
    clock = StationClock(wall)
    v = feed(clock, wall, 1, 0.0, 10.0, 0.2)
    assert clock.rate == 1.0  # not yet a first window (0.1 s between the samples)
    before = clock.now()
    v = feed(clock, wall, 1, v, 10.0, 0.2)
    assert clock.rate == pytest.approx(10.0)
    # At 1x until the rate was learned, at a sample 0.1 or 0.2 s later: no jump either way.
    assert 0.1 - 1e-9 <= clock.now() - before <= 0.1 + 10 * 0.1 + 1e-9
    t0, w0 = clock.now(), wall.t
    feed(clock, wall, 1, v, 10.0, 3.0)
    assert clock.now() - t0 == pytest.approx(10.0 * (wall.t - w0), rel=1e-6)
    assert clock.to_wall_s(5.0) == pytest.approx(0.5)
    assert clock.vehicle_rate(1) == pytest.approx(10.0)


def test_late_copies_gaps_and_restarts_do_not_bend_the_rate() -> None:
    wall = Wall()
    clock = StationClock(wall)
    v = feed(clock, wall, 1, 0.0, 5.0, 3.0)
    assert clock.rate == pytest.approx(5.0)
    for _ in range(30):  # the same clock heard late over 40 MHz, 1.5 s behind
        wall.t += 0.1
        v += 0.5
        clock.observe(1, v)
        clock.observe(1, v - 1.5)
    assert clock.rate == pytest.approx(5.0)
    wall.t += 20.0  # dark for 20 s (under water): no samples, then a 2x stretch
    v = feed(clock, wall, 1, v + 100.0, 2.0, 3.0)
    assert clock.rate == pytest.approx(2.0)
    feed(clock, wall, 1, 1.0, 2.0, 3.0)  # restarted: its clock went back to 1 s
    assert clock.rate == pytest.approx(2.0)


def test_the_fastest_recent_vehicle_sets_the_rate_and_a_fixed_clock_ignores_all() -> None:
    wall = Wall()
    clock = StationClock(wall)
    slow, fast = 0.0, 0.0
    for _ in range(40):
        wall.t += 0.1
        slow, fast = slow + 0.2, fast + 0.8
        clock.observe(1, slow)
        clock.observe(2, fast)
    assert clock.rate == pytest.approx(8.0)
    fixed = StationClock(wall, follow_vehicle=False)
    feed(fixed, wall, 1, 0.0, 8.0, 3.0)
    assert fixed.rate == 1.0


def test_station_sleep_is_station_seconds_and_the_virtual_loop_costs_no_wall_time() -> None:
    async def main() -> tuple[float, float]:
        loop = asyncio.get_running_loop()
        clock = StationClock(loop.time)
        clock._set_rate(4.0)
        t0, s0 = loop.time(), clock.now()
        await clock.sleep(3600.0)  # an hour of station time: 900 s of loop time
        return loop.time() - t0, clock.now() - s0

    loop_s, station_s = run_virtual(main)
    assert loop_s == pytest.approx(900.0) and station_s == pytest.approx(3600.0)


def test_a_virtual_loop_with_nothing_to_wake_it_says_so() -> None:
    async def stuck() -> None:
        await asyncio.get_running_loop().create_future()

    loop = VirtualTimeLoop()
    try:
        with pytest.raises(VirtualTimeDeadlockError, match="no timer"):
            loop.run_until_complete(stuck())
    finally:
        loop.close()


def test_a_clocked_process_ticks_at_each_multiple_before_that_instants_timers() -> None:
    seen: list[tuple[str, float]] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        loop.every(0.25, lambda: seen.append(("tick", loop.time())))
        loop.call_at(0.5, lambda: seen.append(("timer", loop.time())))
        await asyncio.sleep(1.0)
        loop.every(None)
        await asyncio.sleep(1.0)  # detached: no more ticks

    run_virtual(main)
    assert seen == [("tick", 0.25), ("tick", 0.5), ("timer", 0.5), ("tick", 0.75),
                    ("tick", 1.0)]


def test_a_tick_that_raises_ends_the_run_with_its_error() -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)

        def tick() -> None:
            if loop.time() >= 3.0:
                raise RuntimeError("the world stopped at 3 s")

        loop.every(1.0, tick)
        await asyncio.get_running_loop().create_future()  # only the ticks keep it going

    with pytest.raises(RuntimeError, match="stopped at 3 s"):
        run_virtual(main)
