"""The autopilot gains of the default vehicle, designed once and kept in ``default_gains.json``.

Designing the gains (``design.design_gains``) trims and linearises the model and analyses every
loop with scipy: about a second, and scipy's 60 MB in the SITL. The design is deterministic,
so for the default vehicle in each water type it is done ahead of time:

    python -m firmware_sim.control.gains_cache write   # after changing the design or physics
    python -m firmware_sim.control.gains_cache check   # exit 1 if the file is out of date

An entry is keyed by everything the design reads: the vehicle parameters (less those only the
batteries read, ``BATTERY_ONLY``), the two design worlds (gravity, air and fluid density) and
the rate. The file also records the hash of the sources the design runs (``SOURCES`` and the
physics kernels'): from other sources it is ignored and the gains are designed afresh, so it
can be out of date (``tests/test_aot.py`` then fails) but never silently wrong.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import sys
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from firmware_sim.control.design import RATE_HZ, AutopilotGains, design_worlds
from firmware_sim.vehicle import kernels
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
from firmware_sim.vehicle.params import replace as replace_params
from world.fluids import FLUIDS, fluid
from world.world import World, WorldParams

CACHE_PATH = Path(__file__).with_name("default_gains.json")
FORMAT = 1

# The design's sources, relative to the directory holding the firmware_sim package (as the
# physics kernels' are, which are added).
SOURCES = ("firmware_sim/control/design.py", "firmware_sim/control/linearize.py",
           "firmware_sim/control/lti.py", "firmware_sim/control/mixer.py",
           "firmware_sim/control/gains_cache.py")

# Parameters only the battery model reads (checked in tests/test_aot.py): a vehicle fitted
# with a bigger pack flies with the default gains.
BATTERY_ONLY = ("motor_efficiency", "aerial_avionics_current_a", "thruster_efficiency",
                "aquatic_avionics_current_a", "lipo_capacity_mah",
                "lipo_internal_resistance_ohm", "nimh_capacity_mah",
                "nimh_internal_resistance_ohm")


@functools.cache
def sources_hash() -> str:
    """Hash of the design's sources and of the physics' (``kernels.physics_hash``)."""
    root = Path(__file__).resolve().parent.parent.parent
    digest = hashlib.sha256(kernels.physics_hash().encode())
    for rel in SOURCES:
        digest.update(b"\0" + rel.encode() + b"\0")
        digest.update((root / rel).read_bytes())
    return digest.hexdigest()[:16]


def _world_values(w: WorldParams) -> list[Any]:
    return [v.tolist() if hasattr(v, "tolist") else float(v) for v in w]


def key(p: VehicleParams, world: World | None) -> str:
    """The entry of a design of vehicle ``p`` in ``world``'s medium."""
    defaults = {name: getattr(DEFAULT_PARAMS, name) for name in BATTERY_ONLY}
    w_air, w_water = design_worlds(world)
    design_input = [list(replace_params(p, **defaults)), _world_values(w_air),
                    _world_values(w_water), RATE_HZ]
    return hashlib.sha256(json.dumps(design_input).encode()).hexdigest()[:24]


def cached_designs() -> list[tuple[str, VehicleParams, World]]:
    """What the file holds: the default vehicle in each water type."""
    return [(name, DEFAULT_PARAMS, World(fluid=fluid(name))) for name in FLUIDS]


# --------------------------------------------------------------------------------------------
# AutopilotGains <-> JSON, driven by the dataclasses' field types


def encode(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, complex):
        return [value.real, value.imag]
    if isinstance(value, tuple):
        return [encode(v) for v in value]
    if isinstance(value, float):
        return float(value)
    return value


def decode(cls: Any, data: Any) -> Any:
    """The value of type ``cls`` (a dataclass or a field annotation) that ``encode`` wrote."""
    if isinstance(cls, type) and dataclasses.is_dataclass(cls):
        hints = typing.get_type_hints(cls)
        return cls(**{f.name: decode(hints[f.name], data[f.name])
                      for f in dataclasses.fields(cls)})
    origin, args = typing.get_origin(cls), typing.get_args(cls)
    if origin in (typing.Union, types.UnionType):
        if data is None:
            return None
        return decode(next(a for a in args if a is not type(None)), data)
    if origin is tuple:
        return tuple(decode(args[0], v) for v in data)
    if cls is complex:
        return complex(data[0], data[1])
    return cls(data)


# --------------------------------------------------------------------------------------------


@functools.cache
def _load() -> dict[str, Any]:
    try:
        data = json.loads(CACHE_PATH.read_text())
    except (OSError, ValueError):
        return {}
    if data.get("format") != FORMAT or data.get("sources") != sources_hash():
        return {}
    designs: dict[str, Any] = data.get("designs", {})
    return designs


def lookup(p: VehicleParams, world: World | None) -> AutopilotGains | None:
    """The cached design of ``p`` in ``world``'s medium, or None (not cached, or the file is
    from other sources)."""
    entry = _load().get(key(p, world))
    return None if entry is None else decode(AutopilotGains, entry["gains"])


def contents() -> dict[str, Any]:
    """The file's contents, designed now (``design._design`` skips the cache)."""
    from firmware_sim.control.design import _design

    designs = {}
    for name, p, world in cached_designs():
        designs[key(p, world)] = {"vehicle": "default", "water": name,
                                  "gains": encode(_design(p, world))}
    return {"format": FORMAT, "sources": sources_hash(), "designs": designs}


def write() -> None:
    CACHE_PATH.write_text(json.dumps(contents(), indent=1) + "\n")
    _load.cache_clear()


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args == ["write"]:
        write()
        print(f"wrote {CACHE_PATH}")
        return 0
    if args == ["check"]:
        current = json.loads(CACHE_PATH.read_text()) if CACHE_PATH.exists() else None
        if current != contents():
            print(f"{CACHE_PATH.name} is out of date: python -m firmware_sim.control.gains_cache "
                  "write")
            return 1
        print(f"{CACHE_PATH.name} is up to date")
        return 0
    print("usage: python -m firmware_sim.control.gains_cache write|check", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
