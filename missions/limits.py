"""How big and how deep a plan file may be, and how a user's value is shown in a message.

A plan comes from a file someone else may have written. Before any parser sees it, a file is
refused with one line if it is larger than ``MAX_PLAN_BYTES`` or nests its arrays and tables
(objects) deeper than ``MAX_NESTING``: Python's ``tomllib`` and ``json`` parse recursively, and
a note of a thousand nested arrays exhausted the stack (RecursionError) where a user should see
a sentence. The limits sit far above what a plan needs:

- size: a phase holds at most ``MISSION_MAX_ITEMS`` (700) MAVLink items, the vehicle's
  storage; a 700-item QGroundControl .plan is about 320 kB, the same mission in TOML about
  70 kB, so ``MAX_PLAN_BYTES`` (1 MiB) leaves room for comments and a fence;
- depth: the deepest a plan nests is 4 (a .plan's ``geoFence.polygons[k].polygon[v]``, a
  fence polygon's points in TOML), so 16 is generous.

``brief(value)``: a value for a message, cut to a few dozen characters (a problem is one line
however long the value that caused it).
"""

from __future__ import annotations

import re
import reprlib
from typing import Any

from missions.errors import Issue, PathKey, PlanError
from missions.performance import DEFAULT

# How many items the vehicle stores in each list (firmware_sim.autopilot.mission): a phase
# needing more is refused.
MISSION_MAX_ITEMS = DEFAULT.mission_max_items

__all__ = ["MAX_NESTING", "MAX_PLAN_BYTES", "MISSION_MAX_ITEMS", "brief", "json_too_deep",
           "named_part", "too_big", "too_deep"]

MAX_PLAN_BYTES = 1024 * 1024
MAX_NESTING = 16

_repr = reprlib.Repr()
_repr.maxstring = _repr.maxother = 48
_repr.maxlist = _repr.maxtuple = _repr.maxdict = 4
_repr.maxlevel = 2


def brief(value: Any) -> str:
    """``repr(value)``, cut short: never more than about 60 characters, never a newline."""
    return _repr.repr(value)


# One token per match, in a single pass (no backtracking): a string, to its closing quote or to
# the end if it has none; a bracket or brace; a comma or a colon; a newline (for the line).
_JSON_TOKEN = re.compile(r'"(?:[^"\\\n]|\\.)*"?|[\[\]{},:\n]')


def json_too_deep(text: str, limit: int = MAX_NESTING) -> tuple[PathKey, int] | None:
    """Where a JSON text first nests deeper than ``limit``: the path of the container that
    does (object keys and array indices, as the parsed document is indexed) and its line
    (1-based); None if it never does. A lexer, not a parser: on text that is not JSON it only
    tries its best, and the parser then says what is wrong."""
    stack: list[list[Any]] = []  # per open container: [is_object, key or index]
    line = 1
    pending_key: str | None = None
    for m in _JSON_TOKEN.finditer(text):
        token = m.group()
        if token == "\n":
            line += 1
        elif token[0] == '"':
            if stack and stack[-1][0] and pending_key is None:
                pending_key = token[1:-1] if len(token) > 1 and token.endswith('"') else token
        elif token == ":":
            if stack and stack[-1][0]:
                stack[-1][1] = pending_key
        elif token == ",":
            if stack and not stack[-1][0]:
                stack[-1][1] += 1
            pending_key = None
        elif token in "[{":
            stack.append([token == "{", None if token == "{" else 0])
            pending_key = None
            if len(stack) > limit:
                return named_part(tuple(part for _, part in stack[:-1] if part is not None)), line
        else:  # ] or }
            if stack:
                stack.pop()
            pending_key = None
    return None


def named_part(path: PathKey) -> PathKey:
    """A deep path cut after its last key: ``note[0][0]...[0]`` is reported as ``note``,
    where the nesting starts, not sixteen indices further."""
    keys = [i for i, part in enumerate(path) if isinstance(part, str)]
    return path[:keys[-1] + 1] if keys else path[:1]


def too_deep(path: PathKey, line: int | None, source: str | None) -> PlanError:
    """The one problem of a file nested past ``MAX_NESTING``."""
    return PlanError([Issue(f"arrays and tables nest more than {MAX_NESTING} deep here: no "
                            "plan nests more than 4, and the file is not read further",
                            named_part(path), line=line, source=source)])


def too_big(size: int, source: str | None) -> PlanError | None:
    """The one problem of a file over ``MAX_PLAN_BYTES`` (None if it is not)."""
    if size <= MAX_PLAN_BYTES:
        return None
    return PlanError([Issue(f"the file is {size} bytes, more than a plan can be ({MAX_PLAN_BYTES}"
                            f" at most: a phase holds {MISSION_MAX_ITEMS} items, the vehicle's "
                            "storage); it is not read", source=source)])
