"""The ground station's errors: a message an operator can act on, in one line, and a class a
program can act on without reading it.

``GcsError`` is the base (and what a local mistake raises: an unknown link, a bad system id, a
command already in flight). Its kinds, by what the vehicle or the radio did:

- ``RefusedError``: the vehicle answered no (a COMMAND_ACK DENIED/FAILED, a MISSION_ACK error,
  a parameter it would not set). ``vehicle_says`` is its own words (the STATUSTEXT that came
  with the answer, as ArduPilot explains "PreArm: ..."), when it gave any.
- ``TimedOutError`` (also a ``TimeoutError``): no answer, or not the state asked for, in time,
  over a link that was up.
- ``NoLinkError`` (also a ``ConnectionError``): nothing heard from the vehicle at all.
- ``ProtocolError``: the vehicle answered, but not as the protocol says.
"""

from __future__ import annotations

from protocols.base import RemoteProtocolError
from protocols.command import CommandRefusedError, CommandTimeoutError
from protocols.mission import MissionRejectedError, MissionTimeoutError
from protocols.params import ParamFetchIncompleteError, ParamRefusedError, ParamTimeoutError

__all__ = ["GcsError", "NoLinkError", "ProtocolError", "RefusedError", "TimedOutError",
           "from_protocol"]


class GcsError(Exception):
    """Something the ground station could not do; ``str()`` is the whole explanation."""


class RefusedError(GcsError):
    """The vehicle said no; ``vehicle_says`` is its STATUSTEXT with the answer, if any."""

    def __init__(self, message: str, vehicle_says: str | None = None) -> None:
        super().__init__(message)
        self.vehicle_says = vehicle_says


class TimedOutError(GcsError, TimeoutError):
    """No answer (or not the state asked for) in time, over a link that was up."""


class NoLinkError(GcsError, ConnectionError):
    """Nothing heard from the vehicle: no heartbeat, or every link dark."""


class ProtocolError(GcsError):
    """The vehicle's answers broke the protocol (a remote protocol error of the core)."""


_REFUSED = (CommandRefusedError, MissionRejectedError, ParamRefusedError)
_TIMED_OUT = (CommandTimeoutError, MissionTimeoutError, ParamTimeoutError,
              ParamFetchIncompleteError)


def from_protocol(message: str, reason: RemoteProtocolError | None, *,
                  vehicle_says: str | None = None, no_link: bool = False) -> GcsError:
    """The error for a protocol core's failed result: ``reason`` is its remote protocol
    error (None: the transfer was cancelled); ``no_link`` when the link was down meanwhile."""
    if no_link:
        return NoLinkError(message)
    if isinstance(reason, _REFUSED):
        return RefusedError(message, vehicle_says)
    if isinstance(reason, _TIMED_OUT):
        return TimedOutError(message)
    if reason is None:
        return GcsError(message)
    return ProtocolError(message)
