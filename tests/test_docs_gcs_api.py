"""docs/gcs.md's "Python API reference" names every public part of the `gcs` API, and nothing
that is gone.

The public API: every name in ``gcs.__all__``; for each exported class (and the types its calls
return: ``LinkState``, ``VehicleState``, ``PhaseReport``) its public methods, properties,
class methods, dataclass fields and the public attributes its ``__init__`` sets. The reference
has a ``### `Class` `` subsection per class (``### Module functions`` for the rest), and in it
one bullet per member or group of members: ``- `name(...)`, `other`: what they do``.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import re
import textwrap
from pathlib import Path

import gcs
from gcs.link import LinkState
from gcs.sequencer import PhaseReport
from gcs.state import VehicleState

DOC = Path(__file__).resolve().parent.parent / "docs" / "gcs.md"
SECTION = "## Python API reference"
RETURNED = (LinkState, VehicleState, PhaseReport)


def _init_attributes(cls: type) -> set[str]:
    """Public attributes ``cls.__init__`` assigns (``self.name = ...``)."""
    init = cls.__dict__.get("__init__")
    if not inspect.isfunction(init) or dataclasses.is_dataclass(cls):
        return set()
    tree = ast.parse(textwrap.dedent(inspect.getsource(init)))
    out = set()
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
                and isinstance(node.value, ast.Name) and node.value.id == "self"):
            out.add(node.attr)
    return out


def public_members(cls: type) -> set[str]:
    names: set[str] = set()
    for klass in cls.__mro__:
        if klass.__module__ in ("builtins", "abc") or klass is object:
            continue
        names.update(klass.__dict__)
        names.update(_init_attributes(klass))
    if dataclasses.is_dataclass(cls):
        names.update(f.name for f in dataclasses.fields(cls))
    if issubclass(cls, BaseException):
        names -= set(dir(BaseException))
    return {n for n in names if not n.startswith("_")}


def public_api() -> set[str]:
    """``Class.member`` for every member, and the bare names of ``gcs.__all__``."""
    api = set(gcs.__all__)
    classes = [getattr(gcs, n) for n in gcs.__all__ if inspect.isclass(getattr(gcs, n))]
    for cls in (*classes, *RETURNED):
        api.add(cls.__name__)
        api.update(f"{cls.__name__}.{m}" for m in public_members(cls))
    return api


def documented_api() -> tuple[set[str], list[str]]:
    """The names the reference documents, and the bullets it could not read."""
    text = DOC.read_text(encoding="utf-8")
    assert SECTION in text, f"docs/gcs.md has no {SECTION!r} section"
    body = text.split(SECTION, 1)[1]
    body = re.split(r"^## ", body, maxsplit=1, flags=re.M)[0]
    names: set[str] = set()
    unreadable: list[str] = []
    owner: str | None = None
    lines: list[str] = []
    for raw in body.splitlines():  # a bullet's indented continuation lines join it
        if raw.startswith("  ") and lines and lines[-1].startswith("- "):
            lines[-1] += " " + raw.strip()
        else:
            lines.append(raw)
    for line in lines:
        heading = re.match(r"^### (.+)$", line)
        if heading:
            title = heading.group(1).strip()
            cls = re.fullmatch(r"`(\w+)`", title)
            owner = cls.group(1) if cls else None
            if cls:
                names.add(owner)
            elif title != "Module functions":
                unreadable.append(f"heading {title!r}: want `Class` or Module functions")
            continue
        if not line.startswith("- "):
            continue
        # The names part: up to the first ": " outside backticks.
        head, ticks = None, 0
        for i, ch in enumerate(line):
            ticks += ch == "`"
            if ch == ":" and ticks % 2 == 0 and line[i + 1:i + 2] in (" ", ""):
                head = line[2:i]
                break
        tokens = re.findall(r"`([A-Za-z_]\w*)(?:\([^`]*\))?`", head or "")
        if head is None or not tokens:
            unreadable.append(f"bullet {line.strip()!r}: want - `name`, ...: what it is")
            continue
        names.update(tokens if owner is None else (f"{owner}.{t}" for t in tokens))
    return names, unreadable


def test_every_public_name_of_gcs_is_documented():
    documented, _ = documented_api()
    missing = sorted(public_api() - documented)
    assert not missing, ("docs/gcs.md, Python API reference, does not document: "
                         + ", ".join(missing))


def test_every_documented_name_still_exists():
    documented, _ = documented_api()
    gone = sorted(documented - public_api())
    assert not gone, ("docs/gcs.md, Python API reference, documents names the code no longer "
                      "has: " + ", ".join(gone))


def test_the_reference_reads_as_a_list_of_names():
    _, unreadable = documented_api()
    assert not unreadable, "docs/gcs.md, Python API reference:\n" + "\n".join(unreadable)


def test_the_link_calls_users_test_with_are_there():
    """The calls a user writing tests needs first, named in the docs page itself."""
    documented, _ = documented_api()
    for name in ("GroundStation.link_states", "GroundStation.best_link",
                 "GroundStation.on_link_change", "GroundStation.wait_vehicle", "LinkState.up"):
        assert name in public_api() and name in documented, name
