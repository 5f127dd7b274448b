"""The pacer's lag reports are true: "SITL slow" only when the simulation fell behind and ran
slower than asked over the last window, with the rate of that window (``sitl.pacing``).

The pacer is sans-IO: these drive it with made-up wall-clock readings, as ``run`` would with
``time.monotonic()``, stepping the simulation as fast as a given machine could."""

from __future__ import annotations

import math

import pytest

from firmware_sim.sitl.pacing import SLOW_FRACTION, Lag, Pacer

STEP_S = 0.01  # one service period of simulated time, as run() advances it


def _drive(pacer: Pacer, rates: list[tuple[float, float]], start_wall: float = 0.0
           ) -> list[Lag]:
    """Run the pacer's loop for each (wall seconds, flat-out speedup the machine manages):
    step 10 ms of simulated time, check, sleep what the pacer asks. Returns the lags."""
    sim, wall = 0.0, start_wall
    lags: list[Lag] = []
    for span, capacity in rates:
        end = wall + span
        while wall < end:
            sim += STEP_S
            wall += STEP_S / capacity  # the compute time of that step
            lag = pacer.check(sim, wall)
            if lag is not None:
                lags.append(lag)
            wall += pacer.wait_s(sim, wall)  # the sleep
    return lags


def test_on_time_it_never_reports() -> None:
    # Asked 3x, the machine could do 3.05x or 30x: on time, never "slow".
    for capacity in (3.05, 30.0):
        assert _drive(Pacer(3.0, 0.0), [(120.0, capacity)]) == []


def test_just_under_the_speedup_is_not_slow_but_below_the_fraction_is() -> None:
    # 2.97x of 3x prints as "3.0x of 3x": jitter, not lag. 2.7x is slow, and says 2.7x.
    assert _drive(Pacer(3.0, 0.0), [(120.0, 2.97)]) == []
    lags = _drive(Pacer(3.0, 0.0), [(60.0, 2.7)])
    assert lags, "2.7x of 3x must be reported"
    for lag in lags:
        assert lag.achieved_speedup == pytest.approx(2.7, rel=0.01)
        assert lag.achieved_speedup < SLOW_FRACTION * 3.0
        assert lag.message(3.0) == f"SITL slow: {lag.achieved_speedup:.3g}x of 3x (last 10 s)"
        assert len(lag.message(3.0)) <= 50  # one STATUSTEXT


def test_a_slow_minute_after_an_hour_on_time_reports_the_minutes_rate() -> None:
    # The old pacer averaged since its last report: an hour on time hid the slow minute
    # ("SITL slow: 3.0x of 3x"). Each window is measured on its own.
    lags = _drive(Pacer(3.0, 0.0), [(3600.0, 10.0), (60.0, 1.5)])
    assert lags
    assert all(lag.achieved_speedup == pytest.approx(1.5, rel=0.02) for lag in lags)
    assert all(lag.message(3.0).startswith("SITL slow: 1.5x of 3x") for lag in lags)


def test_persistent_slowness_is_reported_once_a_window() -> None:
    lags = _drive(Pacer(10.0, 0.0, window_s=10.0), [(100.0, 4.0)])
    assert 8 <= len(lags) <= 10
    assert all(lag.window_s == pytest.approx(10.0, abs=0.01) for lag in lags)


def test_a_stall_it_catches_up_from_is_not_slow() -> None:
    # One 2 s stall (a disk, a compile) on a machine that can do 20x when asked 5x: behind
    # for a moment, then flat out until back on schedule, within the window.
    pacer = Pacer(5.0, 0.0)
    sim, wall, lags = 0.0, 0.0, []
    while wall < 60.0:
        sim += STEP_S
        wall += STEP_S / 20.0 + (2.0 if math.isclose(sim, 12.0, abs_tol=STEP_S / 2) else 0.0)
        lag = pacer.check(sim, wall)
        if lag is not None:
            lags.append(lag)
        wall += pacer.wait_s(sim, wall)
    assert lags == []
    assert pacer.behind_s(sim, wall) <= 0.0  # caught up, and pacing again


def test_after_a_report_it_does_not_sprint_to_make_up_the_loss() -> None:
    pacer = Pacer(2.0, 0.0, window_s=5.0)
    lags = _drive(pacer, [(5.5, 1.0)])  # half the speed asked, for one window and a half
    assert len(lags) == 1 and lags[0].behind_s == pytest.approx(5.0, rel=0.05)
    # The schedule restarted at the report (5 s): at 5.5 s, with 5.5 s simulated, it owes the
    # half second since (1 s due, 0.5 done), not the 5.5 s owed since the start.
    assert pacer.behind_s(5.5, 5.5) == pytest.approx(0.5, abs=0.05)


def test_flat_out_and_bad_arguments() -> None:
    assert _drive(Pacer(math.inf, 0.0), [(30.0, 0.5)]) == []
    assert Pacer(math.inf, 0.0).wait_s(1e6, 0.0) == 0.0
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError):
            Pacer(bad, 0.0)
    with pytest.raises(ValueError):
        Pacer(1.0, 0.0, window_s=0.0)
