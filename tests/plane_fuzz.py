"""Hostile payloads for the simulation plane's fuzz tests (``test_plane_limits``, sans-IO, and
``test_zenoh_fuzz``, over zenoh to a real SITL): seeded, so a failure replays."""

from __future__ import annotations

import json
import random

_FIELDS = ["op", "fault", "faults", "schedule", "kind", "direction", "id", "ids", "after_s",
           "duration_s", "start_s", "extra_latency_s", "bit_rate_bps", "probability",
           "bit_flips", "delay_s", "extra_loss_db", "loss_probability", "burst_p", "burst_r"]
_ATOMS = [None, True, False, 0, -1, 1, 2**63, -(2**63), 1e300, -1e300, 1e-300, 0.5, 3.5, 1e9,
          "", "inject", "schedule", "list", "clear", "blackout", "degrade", "bandwidth",
          "corrupt", "both", "up", "down", "\u0000", "é" * 50]


def _value(rng: random.Random, depth: int) -> object:
    r = rng.random()
    if depth > 3 or r < 0.55:
        return rng.choice(_ATOMS)
    if r < 0.75:
        return [_value(rng, depth + 1) for _ in range(rng.randrange(4))]
    return {rng.choice(_FIELDS): _value(rng, depth + 1) for _ in range(rng.randrange(5))}


def fuzz_payloads(rng: random.Random, n: int) -> list[bytes]:
    """Random bytes, deep nesting, huge numbers, wrong types, truncated JSON and plausible
    requests with one field wrong: what the zenoh fuzz sends too."""
    plausible = [
        {"op": "inject", "fault": {"kind": "blackout", "duration_s": 0.5}},
        {"op": "schedule", "schedule": [{"after_s": 1.0, "fault": {"kind": "degrade",
                                                                   "extra_loss_db": 3}}]},
        {"op": "clear"}, {"op": "list"}, {"kind": "corrupt"}, [{"kind": "duplicate"}],
        {"op": "clear", "ids": [1, 2]}, {"kind": "bandwidth", "bit_rate_bps": 5000},
    ]
    out = []
    for _ in range(n):
        r = rng.random()
        if r < 0.15:
            out.append(rng.randbytes(rng.randrange(1, 300)))
        elif r < 0.25:
            out.append((rng.choice("[{") * rng.randrange(5, 3000)).encode())
        elif r < 0.35:
            out.append(b'{"kind": "degrade", "extra_latency_s": '
                       + rng.choice([b"1e308", b"1e999", b"-0", b"9" * 400, b"NaN"]) + b"}")
        elif r < 0.5:
            text = json.dumps(rng.choice(plausible))
            out.append(text[:rng.randrange(len(text))].encode())
        elif r < 0.6:
            out.append(json.dumps(rng.choice(plausible)).encode())
        elif r < 0.8:
            out.append(json.dumps(_value(rng, 0)).encode())
        else:
            body = json.loads(json.dumps(rng.choice(plausible)))
            target = body if isinstance(body, dict) else body[0]
            if "fault" in target and isinstance(target["fault"], dict):
                target = target["fault"]
            target[rng.choice(_FIELDS)] = _value(rng, 2)
            out.append(json.dumps(body).encode())
    return out
