"""The compiled physics without numba at import time: ahead-of-time when built, JIT otherwise.

Every physics function (rotation, rotors, hull, contact, dynamics, RK4, terrain) is a plain
Python function decorated with ``kernel``; that Python source is the only source of the
physics. A ``Kernel`` is called like the function and runs one of two compilations of it:

- **AOT**: ``python -m firmware_sim.vehicle.aot build`` (run by ``make`` after install)
  compiles the kernels declared with ``aot=`` into a plain CPython extension
  (``_aot_kernels_<hash>``, next to this file, git-ignored) that needs only numpy, so the SITL
  never loads numba or LLVM (about 140 MB). The hash is of the kernels' sources
  (``SOURCES``) and of the parameter tuples' fields: a build from other sources is never
  loaded.
- **JIT**: ``numba.njit(cache=True)`` on first call, numba imported then. Used for kernels
  without an AOT export, when no fresh build exists, and inside compiled code (numba sees a
  Kernel as its dispatcher, ``_numba_type_``).

``AMPHIB_KERNELS`` chooses: ``auto`` (default: AOT when fresh, else JIT), ``jit``, or ``aot``
(an exported kernel fails if there is no fresh build; for tests and benchmarks).

``aot`` declares the exported signature as ``"arg, arg, ... -> result"`` with the tokens of
``ARGUMENTS`` (``P`` is ``VehicleParams``, ``W`` is ``WorldParams``); results are numba type
expressions over the same names. AOT arguments are checked and converted before the call
(float64, C-contiguous, right dimension): the extension itself would read any buffer it is
given as the declared type.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import inspect
import os
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any, Generic, ParamSpec, TypeVar, overload

import numpy as np

Args = ParamSpec("Args")
Result = TypeVar("Result")

MODE_ENV = "AMPHIB_KERNELS"
MODES = ("auto", "jit", "aot")
AOT_PREFIX = "_aot_kernels_"
PACKAGE = "firmware_sim.vehicle"

# Every file the compiled kernels depend on, relative to the firmware_sim package: the kernel
# modules, the state layout, this file and the builder. Of the parameter tuples the kernels
# take, only their layout matters (``layout``), not the rest of params.py and world.py.
SOURCES = (
    "vehicle/kernels.py",
    "vehicle/aot.py",
    "vehicle/state.py",
    "vehicle/rotation.py",
    "vehicle/rotors.py",
    "vehicle/rigid_body.py",
    "vehicle/hydro.py",
    "vehicle/contact.py",
    "vehicle/dynamics.py",
    "vehicle/integrator.py",
    "world/terrain.py",
)

# A parallel kernel's loop is written ``for i in prange(n)``: plain ``range`` until the kernel
# is JIT-compiled, when its module's ``prange`` becomes ``numba.prange``.
prange = range

REGISTRY: dict[str, Kernel[..., Any]] = {}


def mode() -> str:
    """The kernel mode from ``AMPHIB_KERNELS`` (see the module docstring)."""
    value = os.environ.get(MODE_ENV, "auto").strip().lower() or "auto"
    if value not in MODES:
        raise ValueError(f"{MODE_ENV}={value!r}: expected one of {', '.join(MODES)}")
    return value


def layout() -> str:
    """The fields of the tuples the kernels take (``VehicleParams``, ``WorldParams``)."""
    from firmware_sim.vehicle.params import VehicleParams
    from firmware_sim.world.world import WorldParams

    return repr((VehicleParams._fields, WorldParams._fields))


@functools.cache
def source_hash() -> str:
    """Hash of ``SOURCES`` and ``layout()``: the AOT module built from them is
    ``AOT_PREFIX + source_hash()``."""
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256(layout().encode())
    for rel in SOURCES:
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


class AotUnavailableError(RuntimeError):
    """``AMPHIB_KERNELS=aot`` and an exported kernel has no fresh AOT build to run."""


# --------------------------------------------------------------------------------------------
# Argument checks for AOT calls (the JIT dispatcher checks its own types).


def _array(ndim: int) -> Callable[[Any], np.ndarray]:
    def convert(value: Any) -> np.ndarray:
        a = np.ascontiguousarray(value, dtype=np.float64)
        if a.ndim != ndim:
            raise TypeError(f"expected a {ndim}-d float array, got shape {a.shape}")
        return a

    return convert


# The parameter tuples last found fit to pass as they are: a simulation passes the same two
# on every step, and checking them again each time cost more than a tenth of the step.
_checked: dict[str, Any] = {"P": None, "W": None}


def _vehicle_params(value: Any) -> Any:
    if value is _checked["P"]:
        return value
    from firmware_sim.vehicle.params import VehicleParams

    if type(value) is not VehicleParams:
        raise TypeError(f"expected VehicleParams, got {type(value).__name__}")
    _checked["P"] = value
    return value


_WORLD_ARRAYS = (("water_polygon", 2), ("piers", 2), ("deck", 1))


def _world_params(value: Any) -> Any:
    if value is _checked["W"]:
        return value
    from firmware_sim.world.world import WorldParams

    if type(value) is not WorldParams:
        raise TypeError(f"expected WorldParams, got {type(value).__name__}")
    for name, ndim in _WORLD_ARRAYS:
        a = getattr(value, name)
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == ndim
                and a.flags.c_contiguous):
            return value._replace(**{n: _array(d)(getattr(value, n)) for n, d in _WORLD_ARRAYS})
    _checked["W"] = value  # fit as it is (its arrays are read-only to the kernels)
    return value


# token -> (numba type expression, converter before an AOT call or None)
ARGUMENTS: dict[str, tuple[str, Callable[[Any], Any] | None]] = {
    "f8": ("float64", None),
    "i8": ("int64", None),
    "b1": ("boolean", None),
    "a1": ("float64[::1]", _array(1)),
    "a2": ("float64[:, ::1]", _array(2)),
    "P": ("P", _vehicle_params),
    "W": ("W", _world_params),
}


def parse_signature(text: str) -> tuple[tuple[str, ...], str]:
    """``"a1, f8, P -> a1"`` -> (("a1", "f8", "P"), "a1")."""
    args, arrow, result = text.partition("->")
    if not arrow:
        raise ValueError(f"AOT signature {text!r} has no '->'")
    tokens = tuple(t.strip() for t in args.split(",") if t.strip())
    for t in tokens:
        if t not in ARGUMENTS:
            raise ValueError(f"AOT signature {text!r}: unknown argument type {t!r}")
    return tokens, result.strip()


def _checked_call(name: str, fn: Callable[..., Any], params: list[str],
                  tokens: tuple[str, ...]) -> Callable[..., Any]:
    """``fn`` behind a wrapper with ``params``' names that converts each argument."""
    if len(params) != len(tokens):
        raise ValueError(f"{name}: {len(params)} parameters, AOT signature has {len(tokens)}")
    scope: dict[str, Any] = {"_fn": fn}
    passed = []
    for param, token in zip(params, tokens, strict=True):
        convert = ARGUMENTS[token][1]
        if convert is None:
            passed.append(param)
        else:
            scope[f"_c_{param}"] = convert
            passed.append(f"_c_{param}({param})")
    source = f"def {name}({', '.join(params)}):\n    return _fn({', '.join(passed)})\n"
    exec(source, scope)  # a wrapper with the kernel's own signature, no *args overhead
    return scope[name]


# --------------------------------------------------------------------------------------------


class Kernel(Generic[Args, Result]):
    """A physics function with its AOT and JIT compilations (see the module docstring)."""

    def __init__(self, fn: Callable[Args, Result], aot: str | None = None,
                 parallel: bool = False) -> None:
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.name = fn.__name__
        self.aot_signature = parse_signature(aot) if aot is not None else None
        self.parallel = parallel
        self._dispatcher: Any = None
        self._aot: Callable[..., Result] | None = None
        self._impl: Callable[..., Result] | None = None
        if self.name in REGISTRY:
            raise ValueError(f"two kernels named {self.name}")
        REGISTRY[self.name] = self

    def __call__(self, *args: Args.args, **kwargs: Args.kwargs) -> Result:
        impl = self._impl
        if impl is None:
            impl = self._impl = self._resolve()
        return impl(*args, **kwargs)

    def __repr__(self) -> str:
        return f"<kernel {self.__module__}.{self.name}>"

    def _resolve(self) -> Callable[..., Result]:
        if self.aot_signature is not None:
            compiled = self.aot
            if compiled is not None:
                return compiled
            if mode() == "aot":
                raise AotUnavailableError(
                    f"{MODE_ENV}=aot but there is no AOT build of these sources "
                    f"({aot_module_name()}): run python -m firmware_sim.vehicle.aot build")
        return self.jit

    @property
    def aot(self) -> Callable[..., Result] | None:
        """The AOT compilation behind argument checks, or None if there is none."""
        if self._aot is None and self.aot_signature is not None:
            module = aot_module()
            fn = getattr(module, self.name, None) if module is not None else None
            if fn is not None:
                params = list(inspect.signature(self.py_func).parameters)
                self._aot = _checked_call(self.name, fn, params, self.aot_signature[0])
        return self._aot

    @property
    def jit(self) -> Any:
        """The numba dispatcher (numba is imported on first use)."""
        if self._dispatcher is None:
            import numba

            if self.parallel:
                self.py_func.__globals__["prange"] = numba.prange
            self._dispatcher = numba.njit(cache=True, parallel=self.parallel)(self.py_func)
        return self._dispatcher

    @property
    def _numba_type_(self) -> Any:
        """How numba types this object where compiled code calls it: as its dispatcher."""
        from numba.core import types

        return types.Dispatcher(self.jit)


@overload
def kernel(fn: Callable[Args, Result]) -> Kernel[Args, Result]: ...


@overload
def kernel(*, aot: str | None = None, parallel: bool = False
           ) -> Callable[[Callable[Args, Result]], Kernel[Args, Result]]: ...


def kernel(fn: Callable[Args, Result] | None = None, *, aot: str | None = None,
           parallel: bool = False) -> Any:
    """Decorator: ``@kernel``, ``@kernel(aot="a1, P -> a1")``, ``@kernel(parallel=True)``."""
    if fn is not None:
        return Kernel(fn)

    def wrap(f: Callable[Args, Result]) -> Kernel[Args, Result]:
        return Kernel(f, aot=aot, parallel=parallel)

    return wrap
