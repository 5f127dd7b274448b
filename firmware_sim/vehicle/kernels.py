"""The firmware's side of the compiled physics: its AOT extension and the vehicle's argument type.

The decorator, the JIT and the AOT argument checks are ``world.kernels`` (the terrain kernels
in the bottom layer use them too). This module adds what only the firmware knows:

- the AOT build: ``python -m firmware_sim.vehicle.aot build`` (run by ``make`` after install)
  compiles every kernel declared with ``aot=`` (the vehicle's and the terrain's) into a plain
  CPython extension (``_aot_kernels_<hash>``, next to this file, git-ignored). The hash is of
  the kernels' sources (``SOURCES``) and of the parameter tuples' fields: a build from other
  sources is never loaded. Importing this module hands that build to ``world.kernels``
  (which imports it through the entry point ``amphib.kernels`` when the terrain is used
  before the firmware, as by the plan checks);
- the ``P`` argument token, ``VehicleParams``.

Every vehicle kernel module imports ``kernel`` from here, so the build and ``P`` are known
before any of them is decorated or called.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
from pathlib import Path
from types import ModuleType
from typing import Any

from world.kernels import (
    MODE_ENV,
    REGISTRY,
    AotUnavailableError,
    Kernel,
    kernel,
    mode,
    prange,
    register_argument,
    use_aot,
)

__all__ = ["FAST_LOOP_SOURCES", "MODE_ENV", "PHYSICS_SOURCES", "REGISTRY", "SOURCES",
           "AotUnavailableError", "Kernel", "aot_module",
           "aot_module_name", "kernel", "mode", "prange", "source_hash"]

AOT_PREFIX = "_aot_kernels_"
PACKAGE = "firmware_sim.vehicle"

# Every file the compiled kernels depend on, relative to the directory holding the firmware_sim
# and world packages: the kernel modules, the state layout, the decorator and the builder. Of
# the parameter tuples the kernels take, only their layout matters (``layout``), not the rest
# of params.py and world.py. The physics' files are the model the control design linearizes
# (``control.gains_cache`` hashes them); the fast loop's are the firmware's compiled loop; the
# build's are this file and the builder.
BUILD_SOURCES = (
    "world/kernels.py",
    "firmware_sim/vehicle/kernels.py",
    "firmware_sim/vehicle/aot.py",
)
PHYSICS_SOURCES = (
    "firmware_sim/vehicle/state.py",
    "firmware_sim/vehicle/rotation.py",
    "firmware_sim/vehicle/rotors.py",
    "firmware_sim/vehicle/rigid_body.py",
    "firmware_sim/vehicle/hydro.py",
    "firmware_sim/vehicle/contact.py",
    "firmware_sim/vehicle/dynamics.py",
    "firmware_sim/vehicle/integrator.py",
    "world/terrain.py",
)
FAST_LOOP_SOURCES = (
    "firmware_sim/fastloop/plant.py",
    "firmware_sim/fastloop/estimation.py",
    "firmware_sim/fastloop/control.py",
    "firmware_sim/fastloop/loop.py",
)
SOURCES = BUILD_SOURCES + PHYSICS_SOURCES + FAST_LOOP_SOURCES


def layout() -> str:
    """The fields of the tuples the kernels take (``VehicleParams``, ``WorldParams``)."""
    from firmware_sim.vehicle.params import VehicleParams
    from world.world import WorldParams

    return repr((VehicleParams._fields, WorldParams._fields))


@functools.cache
def source_hash() -> str:
    """Hash of ``SOURCES`` and ``layout()``: the AOT module built from them is
    ``AOT_PREFIX + source_hash()``."""
    return _hash(SOURCES)


@functools.cache
def physics_hash() -> str:
    """Hash of ``PHYSICS_SOURCES`` and ``layout()``: what the control design depends on."""
    return _hash(PHYSICS_SOURCES)


def _hash(sources: tuple[str, ...]) -> str:
    root = Path(__file__).resolve().parent.parent.parent
    digest = hashlib.sha256(layout().encode())
    for rel in sources:
        digest.update(b"\0" + rel.encode() + b"\0")
        digest.update((root / rel).read_bytes())
    return digest.hexdigest()[:16]


def aot_module_name() -> str:
    return AOT_PREFIX + source_hash()


@functools.cache
def aot_module() -> ModuleType | None:
    """The fresh AOT extension, or None (mode ``jit``, or no build from these sources)."""
    if mode() == "jit":
        return None
    try:
        return importlib.import_module(f"{PACKAGE}.{aot_module_name()}")
    except ImportError:
        return None


# The parameter tuple last found fit to pass as it is: a simulation passes the same one on
# every step, and checking it again each time cost more than a tenth of the step.
_checked: list[Any] = [None]


def _vehicle_params(value: Any) -> Any:
    if value is _checked[0]:
        return value
    from firmware_sim.vehicle.params import VehicleParams

    if type(value) is not VehicleParams:
        raise TypeError(f"expected VehicleParams, got {type(value).__name__}")
    _checked[0] = value
    return value


register_argument("P", "P", _vehicle_params)
# Through the module's name, so a patched aot_module (or source_hash) is the one asked.
use_aot(lambda: aot_module())
