"""What every protocol core shares: the dialect, the peer address, and the error kinds.

Errors are kept apart as in h11: a ``LocalProtocolError`` is our own caller misusing a core
(calling upload while one is running); a ``RemoteProtocolError`` is the peer breaking the
protocol or giving up (a NACK, a timeout after every retry). Cores never raise for a peer's bad
message on the wire: they answer it (NACK, ignore) and, where a caller waits, report a
``RemoteProtocolError`` through their result.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["LocalProtocolError", "Peer", "RemoteProtocolError", "encode", "mavlink"]


def encode(msg: mavlink.MAVLink_message, mav: mavlink.MAVLink) -> bytes:
    """One frame of ``msg`` from ``mav``'s system, with the next sequence number.

    ``msg.pack(mav)`` alone stamps ``mav.seq`` without advancing it (pymavlink advances it in
    ``MAVLink.send``, which needs a file); every frame would then carry the same sequence
    number and the receiver could not count losses."""
    frame = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(frame)
    return frame


@dataclass(frozen=True)
class Peer:
    """A MAVLink system and component: who sent a request, and so who gets the answer."""

    system: int
    component: int

    @classmethod
    def of(cls, msg: mavlink.MAVLink_message) -> Peer:
        """The sender of a received message."""
        return cls(msg.get_srcSystem(), msg.get_srcComponent())


class LocalProtocolError(RuntimeError):
    """Our side used a protocol core wrongly; a programming error."""


class RemoteProtocolError(RuntimeError):
    """The other side refused, broke the protocol, or stopped answering."""
