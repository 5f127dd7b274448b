"""Build the physics kernels ahead of time into a CPython extension that needs only numpy.

    python -m firmware_sim.vehicle.aot build [--force]   # make runs this after installing
    python -m firmware_sim.vehicle.aot status

``build`` compiles every kernel declared with ``@kernel(aot=...)`` (see ``kernels``) with
numba's ``pycc`` into ``firmware_sim/vehicle/_aot_kernels_<hash>.<ext>``, the hash being that of
the kernels' sources, and removes the builds of other sources. It does nothing when the build
of the current sources exists and loads (unless ``--force``). The extension is compiled from
the same Python functions numba JIT-compiles: one source of truth for the physics. It takes
20 s to a minute and needs a C compiler and the Python headers (numba's pycc calls them).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.machinery
import os
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from firmware_sim.vehicle import kernels

PACKAGE_DIR = Path(__file__).resolve().parent


def load_kernel_modules() -> dict[str, kernels.Kernel[..., Any]]:
    """Import every module of ``kernels.SOURCES`` (the files the build's hash covers, so a
    kernel module is listed once); the registry of all kernels."""
    for rel in kernels.SOURCES:
        importlib.import_module(rel.removesuffix(".py").replace("/", "."))
    return dict(kernels.REGISTRY)


def exported() -> list[kernels.Kernel[..., Any]]:
    """The kernels the AOT extension exports, in name order."""
    return sorted((k for k in load_kernel_modules().values() if k.aot_signature is not None),
                  key=lambda k: k.name)


def extension_path(name: str | None = None) -> Path:
    """Where the extension of the current sources (or of module ``name``) lives."""
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return PACKAGE_DIR / f"{name or kernels.aot_module_name()}{suffix}"


def stale_builds() -> list[Path]:
    """AOT builds in the package from other sources."""
    current = extension_path().name
    return sorted(p for p in PACKAGE_DIR.glob(f"{kernels.AOT_PREFIX}*") if p.name != current)


def importable() -> bool:
    """Whether the build of the current sources exists and loads (it may not after numpy or
    the interpreter changed under it)."""
    try:
        importlib.import_module(f"{kernels.PACKAGE}.{kernels.aot_module_name()}")
    except ImportError:
        return False
    return True


def numba_signature(signature: tuple[tuple[str, ...], str]) -> Any:
    """The numba signature of a kernel's ``aot`` declaration (result ``none``: the kernel
    returns nothing, it writes into its arrays)."""
    from numba import typeof, types

    from firmware_sim.vehicle.params import DEFAULT_PARAMS
    from world.world import World

    names: dict[str, Any] = {
        "f8": types.float64, "i8": types.int64, "b1": types.boolean,
        "a1": types.float64[::1], "a2": types.float64[:, ::1],
        # numba's typeof and pycc carry no annotations.
        "P": typeof(DEFAULT_PARAMS),  # type: ignore[no-untyped-call]
        "W": typeof(World().compiled()),  # type: ignore[no-untyped-call]
        "Tuple": types.Tuple, "UniTuple": types.UniTuple, "none": types.none,
    }
    args, result = signature
    return eval(result, {"__builtins__": {}}, names)(*(names[a] for a in args))


def build(force: bool = False, log: Callable[[str], None] = print) -> Path:
    """Compile the exported kernels (see the module docstring); the extension's path."""
    target = extension_path()
    if target.exists() and not force and importable():
        log(f"{target.name}: up to date")
        return target
    from numba.core.errors import NumbaPendingDeprecationWarning

    with warnings.catch_warnings():
        # numba 0.57+ marks pycc "pending deprecation" (its replacement is not released).
        warnings.filterwarnings("ignore", category=NumbaPendingDeprecationWarning,
                                message=".*'pycc' module is pending deprecation")
        from numba.pycc.cc import CC

    t0 = time.monotonic()
    name = kernels.aot_module_name()
    cc = CC(name)  # type: ignore[no-untyped-call]
    todo = exported()
    for k in todo:
        assert k.aot_signature is not None
        cc.export(k.name, numba_signature(k.aot_signature))(k.py_func)  # type: ignore[no-untyped-call]
    with tempfile.TemporaryDirectory(dir=PACKAGE_DIR, prefix=".aot-build-") as tmp:
        cc.output_dir = tmp
        cc.compile()
        built = Path(tmp) / target.name
        os.replace(built, target)  # atomic: a process importing it sees all or nothing
    for old in stale_builds():
        old.unlink(missing_ok=True)
    log(f"{target.name}: built {len(todo)} kernels in "
        f"{time.monotonic() - t0:.0f} s")
    return target


def status() -> str:
    """One line per fact: mode, the current sources' build, stale builds."""
    target = extension_path()
    state = "missing" if not target.exists() else "loads" if importable() else "does not load"
    lines = [f"mode: {kernels.mode()} ({kernels.MODE_ENV})",
             f"sources hash: {kernels.source_hash()}",
             f"build: {target.name} {state}"]
    lines += [f"stale build: {p.name}" for p in stale_builds()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m firmware_sim.vehicle.aot",
                                     description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="compile the exported kernels (if not up to date)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    sub.add_parser("status", help="say whether the build of the current sources exists")
    args = parser.parse_args(argv)
    if args.command == "build":
        build(force=args.force)
    else:
        print(status())
    return 0


if __name__ == "__main__":
    sys.exit(main())
