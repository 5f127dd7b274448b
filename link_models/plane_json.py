"""JSON from the simulation plane, parsed within bounds: whatever arrives over zenoh is
someone else's bytes, so nothing here recurses on them, grows without limit or raises anything
but ``PayloadError`` (a ``ValueError``) with one line saying why.

Before ``json.loads`` ever sees a payload, ``loads_bounded`` checks its size and scans its
brackets without recursion: Python's decoder recurses once per ``[`` or ``{``, and a kilobyte of
``[`` used to end the SITL with a RecursionError. Then the decoder runs with hooks that refuse
what JSON allows but nothing here means: NaN and Infinity, integers longer than any field
needs, and a key given twice (the last would silently win).
"""

from __future__ import annotations

import json
import re
from typing import Any

MAX_INT_DIGITS = 20
"""No field takes an integer longer than this (a fault id, bit flips): refuse, don't convert
(CPython converts a huge literal in quadratic time)."""

# A JSON string (escapes included; an unterminated one runs to the end) or a bracket. Strings
# are matched whole so that brackets inside them are not counted.
_TOKENS = re.compile(r'"(?:[^"\\]|\\.)*"?|[\[\]{}]', re.DOTALL)


class PayloadError(ValueError):
    """A payload refused before or while parsing; the message is one line."""


def nesting_depth(text: str, limit: int) -> int:
    """The deepest nesting of arrays and objects in ``text``, counted without recursion; stops
    counting (returns ``limit + 1``) as soon as ``limit`` is passed."""
    depth = deepest = 0
    for match in _TOKENS.finditer(text):
        token = match.group()
        if token in ("[", "{"):
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > limit:
                    return deepest
        elif token in ("]", "}"):
            depth = max(depth - 1, 0)
    return deepest


def _refuse_constant(name: str) -> Any:
    raise PayloadError(f"{name} is not a number here")


def _bounded_int(text: str) -> int:
    digits = text.lstrip("-")
    if len(digits) > MAX_INT_DIGITS:
        raise PayloadError(f"an integer of {len(digits)} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise PayloadError(f"field {key[:40]!r} given twice")
        out[key] = value
    return out


def loads_bounded(payload: bytes | str, *, max_bytes: int, max_depth: int,
                  what: str = "the request") -> Any:
    """``payload`` parsed as JSON, or ``PayloadError``: over ``max_bytes`` bytes, not UTF-8,
    nested deeper than ``max_depth`` arrays/objects, not JSON, NaN/Infinity, an over-long
    integer or a duplicate key."""
    raw = payload.encode() if isinstance(payload, str) else payload
    if len(raw) > max_bytes:
        raise PayloadError(f"{what} is {len(raw)} bytes (at most {max_bytes})")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PayloadError(f"{what} is not UTF-8 (byte {exc.start})") from None
    depth = nesting_depth(text, max_depth)
    if depth > max_depth:
        raise PayloadError(f"{what} nests more than {max_depth} levels of arrays/objects")
    try:
        return json.loads(text, parse_constant=_refuse_constant, parse_int=_bounded_int,
                          object_pairs_hook=_unique_keys)
    except PayloadError as exc:
        raise PayloadError(f"{what}: {exc}") from None
    except (ValueError, RecursionError) as exc:  # RecursionError: cannot, but never crash
        raise PayloadError(f"{what} is not JSON: {str(exc).splitlines()[0][:120]}") from None
