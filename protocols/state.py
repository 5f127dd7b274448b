"""The one way a protocol core writes its state machine: transitions as data.

A core's rules are a ``TransitionTable``: for each state, the events it accepts and what each
leads to. The table is the specification; the code around it only classifies what happened
into an event and carries out the step. Two rules make the tables trustworthy:

- A pair the table does not list raises ``LocalProtocolError``: the core (or its caller)
  produced an event the state does not allow, which is a bug on our side, never something to
  pass over quietly.
- What a peer sends can arrive in any state, so a core's table lists every message event in
  every state where it can arrive, including the ones it deliberately does nothing with (a
  duplicate item after a retry, a stray ACK): those are listed as an explicit ``ignore`` or
  ``re-answer``, and tests check the table is complete over them. A remote's misbehaviour is
  then always a row of the table, and answered (NACK, ignore) as that row says; it is reported
  as a ``RemoteProtocolError`` through the core's results, never raised.

The value of a row is the next state where the event alone decides it (commands, parameter
fetches), or a ``Rule`` where the message's content decides among a few states (a mission item
can be the last one, or refused): the rule names the action and every state it may lead to,
and ``Rule.check`` holds the action to that.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping
from dataclasses import dataclass
from typing import Generic, TypeVar

from protocols.base import LocalProtocolError

__all__ = ["Rule", "TransitionTable"]

S = TypeVar("S", bound=Hashable)
E = TypeVar("E", bound=Hashable)
V = TypeVar("V")
A = TypeVar("A")


class TransitionTable(Generic[S, E, V]):
    """``(state, event) -> V``, written as ``{state: {event: V}}``; ``name`` is for errors.

    ``V`` is the next state, or a ``Rule``. Frozen at construction: a core's rules do not
    change while it runs."""

    __slots__ = ("_rows", "name")

    def __init__(self, name: str, rows: Mapping[S, Mapping[E, V]]) -> None:
        self.name = name
        self._rows: dict[S, dict[E, V]] = {state: dict(events) for state, events in rows.items()}

    def lookup(self, state: S, event: E) -> V:
        """What ``event`` does in ``state``; LocalProtocolError if the table does not say."""
        try:
            return self._rows[state][event]
        except KeyError:
            raise LocalProtocolError(
                f"{self.name}: no transition from {_label(state)} on {_label(event)}"
            ) from None

    def listed(self, state: S, event: E) -> bool:
        return event in self._rows.get(state, {})

    @property
    def states(self) -> tuple[S, ...]:
        """The states that have rows (a final state may have none)."""
        return tuple(self._rows)

    def pairs(self) -> Iterable[tuple[S, E]]:
        """Every listed (state, event)."""
        return ((s, e) for s, events in self._rows.items() for e in events)

    def unlisted(self, states: Iterable[S], events: Iterable[E]) -> list[tuple[S, E]]:
        """The pairs of ``states`` x ``events`` the table lacks (for completeness tests)."""
        wanted = list(events)
        return [(s, e) for s in states for e in wanted if not self.listed(s, e)]


@dataclass(frozen=True)
class Rule(Generic[S, A]):
    """A row whose next state the message's content decides: ``action`` does the work and
    must leave the core in one of ``to``."""

    action: A
    to: frozenset[S]

    @classmethod
    def of(cls, action: A, *to: S) -> Rule[S, A]:
        return cls(action, frozenset(to))

    def check(self, table: TransitionTable[S, E, Rule[S, A]], state: S, event: E,
              landed: S) -> None:
        """LocalProtocolError if the action left the core in a state its row does not list."""
        if landed not in self.to:
            raise LocalProtocolError(
                f"{table.name}: {_label(event)} in {_label(state)} led to {_label(landed)}, "
                f"which its row does not list"
            )


def _label(value: object) -> str:
    name = getattr(value, "name", None)  # an Enum member reads better by its name
    return name if isinstance(name, str) else repr(value)
