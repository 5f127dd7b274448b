"""Quantities with explicit units, as the plan format writes them.

A quantity is written either with its unit in the key name and a plain number
(``alt_m = 3``, ``time_s = 30``, ``speed_m_s = 0.25``), the canonical form that ``save``
writes, or with the unit in a string value (``alt = "10 ft"``, ``time = "2 min"``), which is
converted to the canonical unit. A bare number without a unit (``alt = 3``), a unit of the
wrong kind (``alt = "3 kg"``) or a key with a unit suffix the format does not use
(``alt_ft = 10``) is refused with a message saying what to write instead.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from missions.limits import brief

__all__ = ["SUFFIX_UNITS", "UNITS", "QuantityError", "Unit", "parse_quantity"]


@dataclass(frozen=True)
class Unit:
    """A canonical unit: its key suffix, its name for messages, the spellings accepted in a
    string value and each one's factor to the canonical unit."""

    suffix: str  # key suffix without the underscore: "m", "s", "m_s", "mah", "pct", "deg"
    symbol: str  # canonical spelling, e.g. "m/s"
    kind: str  # "length", "time", ...
    spellings: dict[str, float]


UNITS: dict[str, Unit] = {
    u.suffix: u
    for u in (
        Unit("m", "m", "length", {"m": 1.0, "cm": 0.01, "mm": 0.001, "km": 1000.0,
                                  "ft": 0.3048}),
        Unit("s", "s", "time", {"s": 1.0, "ms": 0.001, "min": 60.0, "h": 3600.0}),
        Unit("m_s", "m/s", "speed", {"m/s": 1.0, "cm/s": 0.01, "km/h": 1.0 / 3.6,
                                     "kn": 1852.0 / 3600.0}),
        Unit("mah", "mAh", "charge", {"mAh": 1.0, "Ah": 1000.0}),
        Unit("pct", "%", "percentage", {"%": 1.0}),
        Unit("deg", "deg", "angle", {"deg": 1.0, "°": 1.0}),
    )
}

#: Every unit suffix a key may end with, longest first (so "_m_s" is tried before "_s").
SUFFIX_UNITS: tuple[str, ...] = tuple(sorted(UNITS, key=len, reverse=True))

# Suffixes people write that the format does not use: recognised only to say so.
_FOREIGN_SUFFIXES = ("ft", "km", "cm", "mm", "min", "ms", "h", "kn", "kmh", "km_h", "cm_s",
                     "mps", "ah", "a", "percent", "rad", "mi", "in", "sec", "secs", "mins")

_VALUE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S.*?)?\s*$")


class QuantityError(ValueError):
    """A value that is not a number in the unit asked for; the message says why."""


def split_unit_key(key: str) -> tuple[str, str | None]:
    """``"max_depth_m"`` -> ``("max_depth", "m")``; a key without a unit suffix -> (key,
    None). Foreign suffixes (``"alt_ft"``) come back too, so a caller can say what is wrong."""
    for suffix in (*SUFFIX_UNITS, *_FOREIGN_SUFFIXES):
        if key.endswith("_" + suffix) and len(key) > len(suffix) + 1:
            return key[: -len(suffix) - 1], suffix
    return key, None


def parse_quantity(value: object, unit: Unit, *, unit_in_key: bool) -> float:
    """``value`` in ``unit``: a plain number if the key carried the unit, else a string
    "number unit". Raises QuantityError saying what is wrong; NaN and infinities are refused
    (a plan has no use for them, and NaN compares false against every limit)."""
    if isinstance(value, bool):
        raise QuantityError(f"expected a number of {unit.symbol}, got {str(value).lower()}")
    if unit_in_key:
        if isinstance(value, str):
            raise QuantityError(
                f"expected a number (the key already gives the unit, {unit.symbol}), got the "
                f"string {brief(value)}")
        if not isinstance(value, int | float):
            raise QuantityError(f"expected a number of {unit.symbol}, got "
                                f"{type(value).__name__}")
        number = float(value)
    else:
        if isinstance(value, int | float):
            raise QuantityError(
                f"{brief(value)} has no unit: put the unit in the key (the _{unit.suffix} suffix, "
                f"{unit.symbol}) or in the value as a string, e.g. \"{value} {unit.symbol}\"")
        if not isinstance(value, str):
            raise QuantityError(f"expected a string \"number unit\", got "
                                f"{type(value).__name__}")
        match = _VALUE.match(value)
        if match is None:
            raise QuantityError(f"cannot read {brief(value)} as a number and a unit "
                                f"(e.g. \"3 {unit.symbol}\")")
        spelled = match.group(2)
        if spelled is None:
            raise QuantityError(f"{brief(value)} has no unit (e.g. \"{match.group(1)} "
                                f"{unit.symbol}\")")
        if spelled not in unit.spellings:
            names = ", ".join(unit.spellings)
            raise QuantityError(f"{brief(spelled)} is not a unit of {unit.kind} (use one of "
                                f"{names})")
        number = float(match.group(1)) * unit.spellings[spelled]
    if not math.isfinite(number):
        raise QuantityError(f"{number} is not a finite number")
    return number
