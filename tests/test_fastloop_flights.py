"""The closed loop flies the pinned flights (``tests/fastloop_flights.py``) as the step-by-step
Python loop flew them before the fast loop was fused: every recorded truth state and input,
twice a second over five flights in air, at the surface and under water, equal to the last
bit. (The fused loop runs the same arithmetic in the same order; a difference of one ulp
anywhere would grow through the closed loop and show here.)"""

from __future__ import annotations

import numpy as np
import pytest

from tests import fastloop_flights
from tests.fastloop_flights import COLUMNS, DATA, FLIGHTS


@pytest.fixture(scope="module")
def pinned() -> dict[str, np.ndarray]:
    with np.load(DATA) as data:
        return {name: data[name] for name in data.files}


@pytest.mark.parametrize("name", sorted(FLIGHTS))
def test_the_flight_is_flown_as_pinned(pinned: dict[str, np.ndarray], name: str) -> None:
    want = pinned[name]
    got = FLIGHTS[name]()
    assert got.shape == want.shape and want.shape[1] == COLUMNS
    diff = np.abs(got - want).max(axis=1)
    first = int(np.argmax(diff > 0.0)) if (diff > 0.0).any() else None
    assert first is None, (f"{name}: differs from t = {want[first, 0]:.1f} s on, by up to "
                           f"{diff.max():.3g}")


def test_step_by_step_flies_the_fused_flight(pinned: dict[str, np.ndarray]) -> None:
    """Every step through ``ClosedLoop.step`` (a callback after each, as tests use), not fused
    runs: the same takeoff from the water, to the last bit."""
    seen = []
    fastloop_flights.EACH[0] = lambda lp: seen.append(lp.now)
    try:
        got = FLIGHTS["takeoff_from_water"]()
    finally:
        fastloop_flights.EACH[0] = None
    assert np.array_equal(got, pinned["takeoff_from_water"])
    assert len(seen) == round(got[-1, 0] * 400)
