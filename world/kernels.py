"""Compiled pure functions without numba at import time: ahead-of-time when built, JIT otherwise.

Every physics function (the world's terrain here, the vehicle's rotation, rotors, hull,
contact, dynamics and RK4 in ``firmware_sim.vehicle``) is a plain Python function decorated
with ``kernel``; that Python source is the only source of the physics. A ``Kernel`` is called
like the function and runs one of two compilations of it:

- **AOT**: the extension module the firmware builds (``python -m firmware_sim.vehicle.aot
  build``, see ``firmware_sim.vehicle.kernels``) and hands to ``use_aot``: a plain CPython
  extension that needs only numpy, so the SITL never loads numba or LLVM (about 140 MB).
- **JIT**: ``numba.njit(cache=True)`` on first call, numba imported then. Used for kernels
  without an AOT export, when no fresh build exists (or no provider is installed: this layer
  finds the firmware's only through packaging metadata, ``AOT_PROVIDERS``), and inside
  compiled code (numba sees a Kernel as its
  dispatcher, ``_numba_type_``).

The decorator lives in the bottom layer because the terrain kernels are shared: the vehicle's
physics calls them compiled, and the plan checks (``missions.geometry``) and the site call
them from Python.

``AMPHIB_KERNELS`` chooses: ``auto`` (default: AOT when fresh, else JIT), ``jit``, or ``aot``
(an exported kernel fails if there is no fresh build; for tests and benchmarks).

``aot`` declares the exported signature as ``"arg, arg, ... -> result"`` with the tokens of
``ARGUMENTS`` (``W`` is ``WorldParams``; ``P``, ``VehicleParams``, is registered by the
firmware with ``register_argument``); results are numba type expressions over the same names.
AOT arguments are checked and converted before the call (float64, C-contiguous, right
dimension): the extension itself would read any buffer it is given as the declared type.
"""

from __future__ import annotations

import functools
import inspect
import os
from collections.abc import Callable
from types import ModuleType
from typing import Any, Generic, ParamSpec, TypeVar, overload

import numpy as np

Args = ParamSpec("Args")
Result = TypeVar("Result")

MODE_ENV = "AMPHIB_KERNELS"
MODES = ("auto", "jit", "aot")

# A parallel kernel's loop is written ``for i in prange(n)``: plain ``range`` until the kernel
# is JIT-compiled, when its module's ``prange`` becomes ``numba.prange``.
prange = range

REGISTRY: dict[str, Kernel[..., Any]] = {}

# Where the AOT extension comes from: a function the firmware registers (``use_aot``) that
# returns the fresh build, or None. Without one, every kernel runs on the JIT.
_aot_loader: list[Callable[[], ModuleType | None]] = []

#: The entry-point group (name ``aot``) of the module that builds and registers the AOT
#: extension, ``firmware_sim.vehicle.kernels`` (pyproject.toml): a process that uses the terrain
#: without having imported the firmware (the plan checks) still runs the AOT build, and this
#: layer imports nothing above it.
AOT_PROVIDERS = "amphib.kernels"
_searched: list[bool] = []


def mode() -> str:
    """The kernel mode from ``AMPHIB_KERNELS`` (see the module docstring)."""
    value = os.environ.get(MODE_ENV, "auto").strip().lower() or "auto"
    if value not in MODES:
        raise ValueError(f"{MODE_ENV}={value!r}: expected one of {', '.join(MODES)}")
    return value


def use_aot(loader: Callable[[], ModuleType | None]) -> None:
    """Take the AOT extension from ``loader`` from now on. A kernel already resolved to its
    JIT (called before the loader was known) resolves again on its next call."""
    _aot_loader[:] = [loader]
    for k in REGISTRY.values():
        k._aot = None
        k._impl = None
        k._unchecked = None


def _find_provider() -> None:
    """Import the installed AOT provider (``AOT_PROVIDERS``), once: it calls ``use_aot``."""
    if _searched:
        return
    _searched.append(True)
    from importlib.metadata import entry_points

    for entry in entry_points(group=AOT_PROVIDERS, name="aot"):
        entry.load()
        return


def aot_module() -> ModuleType | None:
    """The fresh AOT extension from the registered loader (or the installed provider's), or
    None (mode ``jit``, no provider, or no build from these sources)."""
    if mode() == "jit":
        return None
    if not _aot_loader:
        _find_provider()
        if not _aot_loader:
            return None
    return _aot_loader[0]()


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


# The parameter tuples last found fit to pass as they are: a simulation passes the same ones
# on every step, and checking them again each time cost more than a tenth of the step.
_checked: dict[str, Any] = {"W": None}


_WORLD_ARRAYS = (("water_polygon", 2), ("piers", 2), ("deck", 1))


def _world_params(value: Any) -> Any:
    if value is _checked["W"]:
        return value
    from world.world import WorldParams

    if type(value) is not WorldParams:
        raise TypeError(f"expected WorldParams, got {type(value).__name__}")
    for name, ndim in _WORLD_ARRAYS:
        a = getattr(value, name)
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == ndim
                and a.flags.c_contiguous):
            fit = {n: _array(d)(getattr(value, n)) for n, d in _WORLD_ARRAYS}
            return value._replace(water_polygon=fit["water_polygon"], piers=fit["piers"],
                                  deck=fit["deck"])
    _checked["W"] = value  # fit as it is (its arrays are read-only to the kernels)
    return value


# token -> (numba type expression, converter before an AOT call or None)
ARGUMENTS: dict[str, tuple[str, Callable[[Any], Any] | None]] = {
    "f8": ("float64", None),
    "i8": ("int64", None),
    "b1": ("boolean", None),
    "a1": ("float64[::1]", _array(1)),
    "a2": ("float64[:, ::1]", _array(2)),
    "W": ("W", _world_params),
}


def register_argument(token: str, numba_type: str,
                      convert: Callable[[Any], Any] | None) -> None:
    """Declare an AOT argument type of a layer above (the firmware's ``P``, ``VehicleParams``),
    before the kernels that take it are decorated."""
    ARGUMENTS[token] = (numba_type, convert)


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
    wrapper: Callable[..., Any] = scope[name]
    return wrapper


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
        self._unchecked: Callable[..., Result] | None = None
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
                    f"{MODE_ENV}=aot but there is no AOT build of these sources for "
                    f"{self.name}: run python -m firmware_sim.vehicle.aot build")
        jitted: Callable[..., Result] = self.jit  # numba's dispatcher, called as the kernel
        return jitted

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
    def unchecked(self) -> Callable[..., Result]:
        """The compilation ``__call__`` runs, without the AOT argument checks: for a caller
        that owns its arguments and made them right once (float64, C-contiguous, the declared
        dimensions; parameter tuples that passed a checked call), in a loop where the checks
        cost more than the kernel (the fused fast loop's calls)."""
        fn = self._unchecked
        if fn is None:
            fn = self._unchecked = self._resolve_unchecked()
        return fn

    def _resolve_unchecked(self) -> Callable[..., Result]:
        if self.aot_signature is not None:
            module = aot_module()
            fn = getattr(module, self.name, None) if module is not None else None
            if fn is not None:
                return fn  # type: ignore[no-any-return]  # the extension's functions are untyped
            if mode() == "aot":
                self._resolve()  # raises AotUnavailableError, as a call would
        return self.jit  # type: ignore[no-any-return]  # numba's dispatcher is untyped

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
