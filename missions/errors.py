"""Problems found in a plan, each located, and the one error that carries them all.

A problem (``Issue``) says where it is twice over: ``path``, the place in the plan's structure
(``("phases", 1, "items", 2)``, shown as ``phases[1].items[2]``), which every plan has however
it was made; and ``line``, the line in the file it came from, when there is one. ``key`` names
the key the problem is about, if any: it picks the line (the key's own line rather than its
item's) and is not shown separately, since the message names it.

Loaders never return a partial plan: they collect every problem they can find and raise one
``PlanError`` listing them all (warnings included, for context), or return a valid plan.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum

__all__ = ["Issue", "PathKey", "PlanError", "Severity", "format_path"]

PathKey = tuple[str | int, ...]


class Severity(StrEnum):
    """An error makes a plan invalid; a warning is shown but the plan stands."""

    ERROR = "error"
    WARNING = "warning"


_KEY_SHOWN = 40  # characters of a key a path shows


def _key_text(key: str) -> str:
    """A key as a path shows it: as written if short and printable, else quoted and cut (a
    file's keys are the file author's: a newline in one must not split a problem's line)."""
    if key and key.isprintable() and len(key) <= _KEY_SHOWN:
        return key
    cut = key[:_KEY_SHOWN]
    return repr(cut) + ("..." if len(key) > _KEY_SHOWN else "")


def format_path(path: PathKey) -> str:
    """``("phases", 1, "items", 2)`` as ``phases[1].items[2]``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            text = _key_text(part)
            out += f".{text}" if out else text
    return out


@dataclass(frozen=True)
class Issue:
    """One problem: where (``source`` file, ``line``, ``path`` in the plan) and what and why
    (``message``, a sentence that says what is wrong and why it matters)."""

    message: str
    path: PathKey = ()
    key: str | None = None
    line: int | None = None
    source: str | None = None
    severity: Severity = Severity.ERROR

    @property
    def is_error(self) -> bool:
        return self.severity is Severity.ERROR

    def located(self, source: str | None, line: int | None) -> Issue:
        """This issue with a file and line filled in (those it already has win)."""
        return Issue(self.message, self.path, self.key,
                     self.line if self.line is not None else line,
                     self.source if self.source is not None else source, self.severity)

    def __str__(self) -> str:
        where = []
        if self.source:
            where.append(self.source if self.line is None else f"{self.source}:{self.line}")
        elif self.line is not None:
            where.append(f"line {self.line}")
        if self.path:
            where.append(format_path(self.path))
        prefix = "warning: " if self.severity is Severity.WARNING else ""
        return ": ".join([*where, prefix + self.message])


class PlanError(ValueError):
    """A plan that cannot be used. ``issues`` lists every problem found (errors first, then
    any warnings); ``str()`` is one line per problem."""

    def __init__(self, issues: Iterable[Issue]) -> None:
        ordered = self.ordered(issues)
        if not any(i.is_error for i in ordered):
            raise ValueError("PlanError needs at least one error")
        self.issues: tuple[Issue, ...] = tuple(ordered)
        super().__init__(self._text())

    @staticmethod
    def ordered(issues: Iterable[Issue]) -> tuple[Issue, ...]:
        """Errors first, then warnings; each in file order (problems without a line last)."""
        return tuple(sorted(issues, key=lambda i: (not i.is_error, i.line is None,
                                                   i.line or 0)))

    @property
    def errors(self) -> tuple[Issue, ...]:
        return tuple(i for i in self.issues if i.is_error)

    @property
    def warnings(self) -> tuple[Issue, ...]:
        return tuple(i for i in self.issues if not i.is_error)

    def _text(self) -> str:
        errors = self.errors
        if len(self.issues) == 1:
            return str(errors[0])
        head = f"{len(errors)} problem{'s' if len(errors) != 1 else ''} found:"
        return "\n".join([head, *(f"  {i}" for i in self.issues)])


def raise_if_errors(issues: Sequence[Issue]) -> None:
    """Raise PlanError if any of ``issues`` is an error."""
    if any(i.is_error for i in issues):
        raise PlanError(issues)
