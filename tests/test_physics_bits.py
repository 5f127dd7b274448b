"""The physics computes what it computed before the compiled step was made faster (issue 16),
to the bit: ``evaluate`` and ``step_evaluate`` on thousands of seeded random states and inputs
in air, at the surface, under water, on the ground and against the bridge, in the three
worlds and a windy one, against ``tests/data/physics_bits.npz`` (written by
``python -m tests.physics_bits``). Both the kernels as the process runs them (the AOT build
when fresh) and numba's JIT."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from firmware_sim.vehicle.dynamics import evaluate
from firmware_sim.vehicle.integrator import step_evaluate
from tests.physics_bits import DATA, FULL, REGIMES, WORLDS, _cases, digest, digests, outputs


@pytest.fixture(scope="module")
def pinned() -> dict[str, np.ndarray]:
    with np.load(DATA) as data:
        return {name: data[name] for name in data.files}


def _kernels(which: str) -> tuple[Any, Any]:
    if which == "jit":
        return evaluate.jit, step_evaluate.jit
    return evaluate, step_evaluate


@pytest.mark.parametrize("which", ["resolved", "jit"])
@pytest.mark.parametrize("regime", sorted(REGIMES))
def test_the_outputs_are_the_pinned_bits(pinned: dict[str, np.ndarray], regime: str,
                                         which: str) -> None:
    x, u = _cases(regime)
    assert np.array_equal(digest(np.concatenate((x, u), axis=1)), pinned[f"{regime}/inputs"]), \
        "the cases are not the ones pinned (the generator or numpy's random streams changed)"
    w = WORLDS[REGIMES[regime][0]]().compiled()
    got = outputs(x, u, w, *_kernels(which))
    full = pinned[f"{regime}/full"]
    assert full.shape == (FULL, got.shape[1])
    for i in range(FULL):
        assert np.array_equal(got[i], full[i]), (
            f"{regime} case {i}: columns {np.flatnonzero(got[i] != full[i]).tolist()} differ, "
            f"by up to {np.max(np.abs(got[i] - full[i])):.3g}")
    differ = np.flatnonzero(np.any(digests(got) != pinned[f"{regime}/digests"], axis=1))
    assert differ.size == 0, f"{regime}: {differ.size} of {len(x)} cases differ: {differ[:10]}"


def test_a_changed_bit_is_seen(pinned: dict[str, np.ndarray]) -> None:
    """The check can fail: one ulp in one output changes the case's digest."""
    regime = sorted(REGIMES)[0]
    x, u = _cases(regime)
    got = outputs(x[:1], u[:1], WORLDS[REGIMES[regime][0]]().compiled())
    assert np.array_equal(digests(got)[0], pinned[f"{regime}/digests"][0])
    got[0, 3] = np.nextafter(got[0, 3], np.inf)
    assert not np.array_equal(digests(got)[0], pinned[f"{regime}/digests"][0])
