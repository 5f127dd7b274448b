"""Seeded random states and inputs in air, at the surface, under water, on the ground and
against the bridge, in the three worlds and the river with wind and a current, and the
physics' outputs at them, pinned to the bit.

``python -m tests.physics_bits`` writes ``tests/data/physics_bits.npz``: for every case the
SHA-256 (its first DIGEST_BYTES) of ``evaluate``'s and ``step_evaluate``'s output bytes, and
the full outputs of the first FULL cases of each regime (so a failure shows by how much). It
was written by the physics as it was before the compiled step was made faster (issue 16: run
from the commit before it), so ``tests/test_physics_bits.py`` checks that every later
version computes the same bits.
"""

from __future__ import annotations

import hashlib
import zlib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from firmware_sim.vehicle.dynamics import N_DIAG, evaluate
from firmware_sim.vehicle.integrator import DEFAULT_RATE_HZ, step_evaluate
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.state import N_INPUT, N_STATE
from world.world import World, WorldParams, dry_land, open_water

DATA = Path(__file__).parent / "data" / "physics_bits.npz"
DT = 1.0 / DEFAULT_RATE_HZ
SEED = 20261225
CASES = 250  # per regime
FULL = 8  # per regime, kept as full values
DIGEST_BYTES = 16  # of each SHA-256: 128 bits are plenty to tell two outputs apart
# Per case: ẋ and the diagnostics of evaluate, then x', ẋ(x') and the diagnostics of
# step_evaluate.
WIDTH = N_STATE + N_DIAG + N_STATE + N_STATE + N_DIAG

def windy_river() -> World:
    """The river with wind and a current (the other worlds have neither)."""
    return replace(World(), current_ned_m_s=(0.4, 1.2, -0.05), wind_ned_m_s=(-3.0, 5.5, 0.7))


WORLDS: dict[str, Callable[[], World]] = {
    "river": World, "open_water": open_water, "dry_land": dry_land, "windy_river": windy_river}

# regime -> (world, north range, east range, down range) of the centre of mass (m). The river
# runs 3 m to 43 m north; its piers stand at (16, 20) and (30, 20), radius 0.6 m, under a deck
# from 5 m to 5.8 m above the water, 17 m to 23 m east. The vehicle is small (hull 4.6 cm
# tall, feet 5 cm below the centre of mass): the surface and the ground are narrow bands.
REGIMES: dict[str, tuple[str, tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "river_air": ("river", (-20.0, 60.0), (-30.0, 30.0), (-30.0, -1.0)),
    "river_surface": ("river", (6.0, 40.0), (-30.0, 15.0), (-0.12, 0.15)),
    "river_under": ("river", (6.0, 40.0), (-30.0, 15.0), (0.3, 3.8)),
    "river_bank": ("river", (-1.0, 7.0), (-30.0, 30.0), (-0.6, 0.8)),
    "river_ground": ("river", (-30.0, 0.0), (-30.0, 30.0), (-0.12, 0.05)),
    "river_pier_16": ("river", (15.0, 17.0), (19.0, 21.0), (-4.0, 3.0)),
    "river_pier_30": ("river", (29.0, 31.0), (19.0, 21.0), (-4.0, 3.0)),
    "river_deck": ("river", (-6.0, 52.0), (16.0, 24.0), (-7.0, -4.0)),
    "open_air": ("open_water", (-100.0, 100.0), (-100.0, 100.0), (-30.0, -1.0)),
    "open_surface": ("open_water", (-100.0, 100.0), (-100.0, 100.0), (-0.12, 0.15)),
    "open_under": ("open_water", (-100.0, 100.0), (-100.0, 100.0), (0.3, 20.0)),
    "dry_air": ("dry_land", (-100.0, 100.0), (-100.0, 100.0), (-30.0, -1.0)),
    "dry_ground": ("dry_land", (-100.0, 100.0), (-100.0, 100.0), (-0.12, 0.05)),
    "windy_air": ("windy_river", (-20.0, 60.0), (-30.0, 30.0), (-30.0, -1.0)),
    "windy_surface": ("windy_river", (6.0, 40.0), (-30.0, 15.0), (-0.12, 0.15)),
    "windy_under": ("windy_river", (6.0, 40.0), (-30.0, 15.0), (0.3, 3.8)),
    "windy_ground": ("windy_river", (-30.0, 0.0), (-30.0, 30.0), (-0.12, 0.05)),
}


def _cases(regime: str) -> tuple[np.ndarray, np.ndarray]:
    """The regime's (CASES, N_STATE) states and (CASES, N_INPUT) inputs, from its seed."""
    _, north, east, down = REGIMES[regime]
    rng = np.random.default_rng([SEED, zlib.crc32(regime.encode())])
    n = CASES
    x = np.empty((n, N_STATE))
    x[:, 0] = rng.uniform(*north, n)
    x[:, 1] = rng.uniform(*east, n)
    x[:, 2] = rng.uniform(*down, n)
    q = rng.normal(size=(n, 4))
    level = rng.random(n) < 0.5  # half nearly level, as a vehicle mostly is
    q[level, 1:] *= 0.1
    q /= np.linalg.norm(q, axis=1)[:, None]
    # Not quite unit, as between renormalisations: the model normalises only its rotation.
    q *= rng.uniform(0.999, 1.001, n)[:, None]
    x[:, 3:7] = q
    x[:, 7:10] = rng.normal(scale=2.0, size=(n, 3))
    x[:, 10:13] = rng.normal(scale=1.0, size=(n, 3))
    x[:, 13:17] = rng.uniform(0.0, P.rotor_speed_max_rad_s, (n, 4))
    x[rng.random(n) < 0.2, 13:17] = 0.0  # rotors stopped
    x[:, 17:18] = rng.uniform(-P.heave_thrust_max_n, P.heave_thrust_max_n, (n, 1))
    x[:, 18:20] = rng.uniform(-P.rear_thrust_max_n, P.rear_thrust_max_n, (n, 2))
    u = np.empty((n, N_INPUT))
    u[:, 0:4] = rng.uniform(-0.2, 1.2, (n, 4))  # past the limits too
    u[:, 4:7] = rng.uniform(-1.3, 1.3, (n, 3))
    return x, u


def outputs(x: np.ndarray, u: np.ndarray, w: WorldParams,
            evaluate_fn: Callable[..., tuple[np.ndarray, np.ndarray]] = evaluate,
            step_fn: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]] = step_evaluate,
            ) -> np.ndarray:
    """(n, WIDTH): each case's evaluate and step_evaluate outputs side by side."""
    out = np.empty((x.shape[0], WIDTH))
    for i in range(x.shape[0]):
        dx, diag = evaluate_fn(x[i], u[i], P, w)
        nx, ndx, ndiag = step_fn(x[i], u[i], DT, P, w)
        out[i] = np.concatenate((dx, diag, nx, ndx, ndiag))
    return out


def digest(values: np.ndarray) -> np.ndarray:
    """(DIGEST_BYTES,) uint8: the start of the SHA-256 of the array's bytes."""
    raw = hashlib.sha256(np.ascontiguousarray(values, dtype=np.float64).tobytes()).digest()
    return np.frombuffer(raw[:DIGEST_BYTES], dtype=np.uint8)


def digests(values: np.ndarray) -> np.ndarray:
    """(n, DIGEST_BYTES) uint8: each row's ``digest``."""
    return np.array([digest(row) for row in values])


def record() -> dict[str, np.ndarray]:
    data: dict[str, np.ndarray] = {}
    for regime, (world, *_) in REGIMES.items():
        x, u = _cases(regime)
        values = outputs(x, u, WORLDS[world]().compiled())
        data[f"{regime}/inputs"] = digest(np.concatenate((x, u), axis=1))
        data[f"{regime}/digests"] = digests(values)
        data[f"{regime}/full"] = values[:FULL]
    return data


def main() -> None:
    np.savez_compressed(DATA, allow_pickle=False, **record())
    print(f"wrote {DATA} ({DATA.stat().st_size // 1024} KB)")


if __name__ == "__main__":
    main()
