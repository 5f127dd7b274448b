"""The vehicle's parameter store: a typed, bounded table of its parameters in a fixed order.

The parameter protocol (``protocols.params.ParamServer``) serves any ``ParamStore``; this is the
vehicle's. Each parameter has a MAV_PARAM_TYPE, a range and a description (``ParamSpec``);
``set`` validates and says why it refuses, in a ``ParamSetResult``. No I/O: persistence is the
vehicle's, which takes the ``ParamChanged`` events the server reports.

Values travel as the float ``param_value`` whatever their type (ArduPilot's cast convention),
so an integer parameter is exact only up to 2**24, and the table refuses values that would not
survive the trip.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

from protocols.base import LocalProtocolError
from protocols.params import (
    INT_PARAM_RANGES,
    MAX_PARAMS,
    REAL32,
    ParamSetResult,
    f32,
    fits_f32,
    param_type_name,
)

__all__ = ["ParamSetResult", "ParamSpec", "ParamTable"]

_NAME_RE = re.compile(r"[A-Z][A-Z0-9_]{0,15}")
_F32_EXACT_INT = 2**24  # beyond this not every integer survives the float transport
# 64-bit types cannot travel as one float and are not offered.
_TABLE_TYPES = frozenset({REAL32, *INT_PARAM_RANGES})


def _fmt(value: float) -> str:
    return f"{value:g}"


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name (ArduPilot style, 1-16 of A-Z 0-9 _), default, type, range, text.

    ``minimum`` and ``maximum`` are inclusive, in the parameter's own unit (``units``)."""

    name: str
    default: float
    param_type: int = REAL32
    minimum: float = -math.inf
    maximum: float = math.inf
    description: str = ""
    units: str = ""


class ParamTable:
    """The vehicle's parameters, in a fixed order (the protocol's indices), typed and bounded.

    Values are held as they travel: float32 for REAL32, integers (as floats) for integer
    types. Iterating yields names in index order.
    """

    def __init__(self, specs: Iterable[ParamSpec]) -> None:
        self._specs: list[ParamSpec] = []
        self._index: dict[str, int] = {}
        self._values: list[float] = []
        for spec in specs:
            self._add(spec)
        if len(self._specs) > MAX_PARAMS:
            raise LocalProtocolError(f"at most {MAX_PARAMS} parameters, got {len(self._specs)}")

    def _add(self, spec: ParamSpec) -> None:
        if not isinstance(spec.name, str) or not _NAME_RE.fullmatch(spec.name):
            raise LocalProtocolError(
                f"parameter name {spec.name!r}: 1-16 characters of A-Z, 0-9, _ "
                "starting with a letter"
            )
        if spec.name in self._index:
            raise LocalProtocolError(f"parameter {spec.name} defined twice")
        if spec.param_type not in _TABLE_TYPES:
            raise LocalProtocolError(
                f"{spec.name}: type {param_type_name(spec.param_type)} cannot travel as a float"
            )
        lo, hi = spec.minimum, spec.maximum
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise LocalProtocolError(f"{spec.name}: bad range {lo}..{hi}")
        problem = self._problem(spec, spec.default)
        if problem is not None:
            raise LocalProtocolError(f"default refused: {problem}")
        self._index[spec.name] = len(self._specs)
        self._specs.append(spec)
        self._values.append(self._stored(spec, spec.default))

    # -- reading --

    def __len__(self) -> int:
        return len(self._specs)

    def __iter__(self) -> Iterator[str]:
        return (s.name for s in self._specs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> float:
        return self._values[self._index[name]]

    def get(self, name: str, default: float | None = None) -> float | None:
        i = self._index.get(name)
        return default if i is None else self._values[i]

    def index_of(self, name: str) -> int:
        """The protocol index of ``name``; KeyError if there is no such parameter."""
        return self._index[name]

    def name_at(self, index: int) -> str:
        """The name at protocol index ``index``; IndexError outside 0..len-1."""
        if not 0 <= index < len(self._specs):
            raise IndexError(f"no parameter at index {index} (table has {len(self._specs)})")
        return self._specs[index].name

    def spec(self, name: str) -> ParamSpec:
        return self._specs[self._index[name]]

    def type_of(self, name: str) -> int:
        return self._specs[self._index[name]].param_type

    def items(self) -> Iterator[tuple[str, float]]:
        return zip((s.name for s in self._specs), list(self._values), strict=True)

    def as_dict(self) -> dict[str, float]:
        """Name to value, in index order (a copy)."""
        return dict(self.items())

    # -- writing --

    def check(self, name: str, value: float) -> ParamSetResult:
        """What ``set`` would do, without doing it."""
        return self._evaluate(name, value, apply=False)

    def set(self, name: str, value: float) -> ParamSetResult:
        """Validate and apply. Refusals (unknown name, NaN/inf, out of range, a fraction for
        an integer type, an integer the float transport cannot carry exactly) leave the value
        unchanged and say why. A value that is not a real number is our caller's bug:
        LocalProtocolError."""
        return self._evaluate(name, value, apply=True)

    def load(self, values: Mapping[str, float]) -> list[ParamSetResult]:
        """Apply saved values (the vehicle restoring its store); the refused ones are reported."""
        return [r for r in (self.set(n, v) for n, v in values.items()) if not r.accepted]

    def _evaluate(self, name: str, value: float, *, apply: bool) -> ParamSetResult:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise LocalProtocolError(f"{name}: value must be a real number, got {value!r}")
        i = self._index.get(name)
        if i is None:
            return ParamSetResult(name, False, None, None, f"{name}: unknown parameter")
        spec, old = self._specs[i], self._values[i]
        problem = self._problem(spec, float(value))
        if problem is not None:
            return ParamSetResult(name, False, old, old, problem)
        new = self._stored(spec, float(value))
        if apply:
            self._values[i] = new
        return ParamSetResult(name, True, new, old)

    @staticmethod
    def _problem(spec: ParamSpec, value: float) -> str | None:
        name = spec.name
        if not math.isfinite(value):
            return f"{name}: {value} is not a finite number"
        if spec.param_type in INT_PARAM_RANGES:
            tname = param_type_name(spec.param_type)
            if value != math.floor(value):
                return f"{name}: {_fmt(value)} is not an integer ({tname})"
            lo, hi = INT_PARAM_RANGES[spec.param_type]
            if not lo <= value <= hi:
                return f"{name}: {_fmt(value)} outside {tname} range {lo}..{hi}"
            if abs(value) > _F32_EXACT_INT and f32(value) != value:
                return f"{name}: {int(value)} is not exact as a float32"
        elif not fits_f32(value) or math.isinf(f32(value)):
            return f"{name}: {_fmt(value)} does not fit a float32"
        if not spec.minimum <= value <= spec.maximum:
            return f"{name}: {_fmt(value)} out of range {_fmt(spec.minimum)}..{_fmt(spec.maximum)}"
        return None

    @staticmethod
    def _stored(spec: ParamSpec, value: float) -> float:
        return float(value) if spec.param_type in INT_PARAM_RANGES else f32(value)
