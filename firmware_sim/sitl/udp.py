"""A MAVLink UDP endpoint as ArduPilot and PX4 SITL have it: the vehicle is the client.

It sends to a ground address (its default peer) and to the peers its owner names: the
senders it has heard valid MAVLink from (``peers.PeerTable``; a datagram alone teaches
nothing). Thin I/O only: datagrams in, datagrams out; parsing and protocols live elsewhere.
"""

from __future__ import annotations

import errno
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol


class BindError(OSError):
    """The local address asked for cannot be bound; ``strerror`` says which and why."""


class PortInUseError(BindError):
    """The local address asked for is taken."""


@dataclass(frozen=True)
class Address:
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


def parse_address(text: str, what: str) -> Address:
    """``HOST:PORT`` (or ``PORT``, on 127.0.0.1) with a clear error naming ``what``."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = "127.0.0.1", text
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not HOST:PORT") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"{what}: port {port} is out of range 0-65535")
    return Address(host or "127.0.0.1", port)


class DatagramPort(Protocol):
    """What a vehicle endpoint needs of its transport: a UDP socket (``UdpEndpoint``) or an
    in-memory link (lockstep). Datagrams in, datagrams out, never blocking."""

    name: str
    default_peer: tuple[str, int]

    @property
    def local_address(self) -> Address: ...

    def receive(self, limit: int = 256) -> list[tuple[bytes, tuple[str, int]]]: ...

    def send(self, data: bytes, peers: Sequence[tuple[str, int]] = (),
             default: bool = True) -> None:
        """To the default peer (unless ``default`` is False) and to each of ``peers`` (a
        port with one far end, such as lockstep's pipe, ignores them)."""
        ...

    def close(self) -> None: ...


class UdpEndpoint:
    """A non-blocking UDP socket bound to ``bind``, sending to ``peer`` and to the peers each
    send names."""

    def __init__(self, name: str, peer: Address, bind: Address = Address("127.0.0.1", 0)
                 ) -> None:
        self.name = name
        self.default_peer = (peer.host, peer.port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((bind.host, bind.port))
        except OSError as exc:
            self._sock.close()
            if exc.errno == errno.EADDRINUSE:
                raise PortInUseError(exc.errno, f"{name}: {bind} is already in use") from None
            raise BindError(exc.errno, f"{name}: cannot bind {bind}: {exc.strerror}") from None
        self._sock.setblocking(False)
        self.sent_datagrams = 0
        self.received_datagrams = 0
        self.send_errors = 0

    @property
    def local_address(self) -> Address:
        host, port = self._sock.getsockname()[:2]
        return Address(host, port)

    def receive(self, limit: int = 256) -> list[tuple[bytes, tuple[str, int]]]:
        """Every datagram waiting (up to ``limit``), with its sender."""
        out: list[tuple[bytes, tuple[str, int]]] = []
        for _ in range(limit):
            try:
                data, addr = self._sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # ICMP port-unreachable from an earlier send surfaces here on Linux: ignore.
                continue
            self.received_datagrams += 1
            out.append((data, (addr[0], addr[1])))
        return out

    def send(self, data: bytes, peers: Sequence[tuple[str, int]] = (),
             default: bool = True) -> None:
        """Send one datagram to the default peer (unless ``default`` is False) and to
        ``peers``; a peer that is not listening is not an error."""
        first = (self.default_peer,) if default else ()
        for addr in (*first, *(p for p in peers if p != self.default_peer or not default)):
            try:
                self._sock.sendto(data, addr)
                self.sent_datagrams += 1
            except OSError:
                self.send_errors += 1

    def close(self) -> None:
        self._sock.close()
