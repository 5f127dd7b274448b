"""Byte transports for the ground station's links, named as pymavlink names them.

- ``udpin:HOST:PORT``: listen there; reply to whoever last sent us valid MAVLink (the vehicle
  is the UDP client in ArduPilot and PX4 SITL, and in ours: it sends to the ground port). The
  transport knows no MAVLink: its owner calls ``adopt_sender()`` for a datagram that held an
  accepted frame, so that a stray datagram cannot turn our replies elsewhere.
- ``udpout:HOST:PORT``: send there from an ephemeral port and take the replies.
- ``tcp:HOST:PORT``: connect as a client; reconnect if the connection drops.
- ``MemoryTransport``: one end of a ``MemoryPipe``, a datagram pipe to something in the same
  process and event loop (lockstep's vehicle, a scripted vehicle in a test); no sockets.

Each transport hands every received chunk to ``on_data(data)`` and sends with ``send(data)``,
never blocking; ``datagrams`` says whether a chunk is a whole datagram (UDP, memory) or a
piece of a byte stream (TCP). Nothing here knows MAVLink.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

OnData = Callable[[bytes], None]
TCP_RETRY_S = 1.0


class ConnectionStringError(ValueError):
    """A connection string that cannot be used; the message says which and why."""


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string."""

    kind: str  # "udpin", "udpout" or "tcp"
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def parse_connection(text: str) -> Endpoint:
    """``udpin:127.0.0.1:14550`` and the like (``udp:`` is ``udpin:``, as in pymavlink)."""
    kind, sep, rest = text.partition(":")
    kind = kind.strip().lower()
    if kind == "udp":
        kind = "udpin"
    if not sep or kind not in ("udpin", "udpout", "tcp"):
        raise ConnectionStringError(
            f"connection {text!r}: expected udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        raise ConnectionStringError(f"connection {text!r}: expected {kind}:HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise ConnectionStringError(f"connection {text!r}: port {port_text!r} is not a number"
                                    ) from None
    if not 0 <= port <= 65535 or (port == 0 and kind != "udpin"):
        raise ConnectionStringError(f"connection {text!r}: port {port} is out of range")
    return Endpoint(kind, host, port)


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, owner: UdpTransport) -> None:
        self.owner = owner

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.owner._received(data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while nobody listens yet: a dead link, not an error.
        self.owner.send_errors += 1


class UdpTransport:
    """``udpin`` or ``udpout`` (see the module docstring)."""

    datagrams = True

    def __init__(self, endpoint: Endpoint, on_data: OnData) -> None:
        self.endpoint = endpoint
        self.on_data = on_data
        self.peer: tuple[str, int] | None = (
            (endpoint.host, endpoint.port) if endpoint.kind == "udpout" else None)
        self._delivering: tuple[str, int] | None = None  # the sender of the datagram in hand
        self.local: tuple[str, int] | None = None
        self.send_errors = 0
        self.unsent = 0  # sends dropped because no peer is known yet (udpin before traffic)
        self._transport: asyncio.DatagramTransport | None = None

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        if self.endpoint.kind == "udpin":
            local = (self.endpoint.host, self.endpoint.port)
        else:
            local = ("127.0.0.1" if self.endpoint.host in ("127.0.0.1", "localhost")
                     else "0.0.0.0", 0)
        try:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Datagrams(self), local_addr=local)
        except OSError as exc:
            raise ConnectionStringError(f"{self.endpoint}: cannot bind {local[0]}:{local[1]}: "
                                        f"{exc.strerror or exc}") from None
        self._transport = transport
        self.local = transport.get_extra_info("sockname")[:2]

    def _received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._delivering = (addr[0], addr[1])
        try:
            self.on_data(data)
        finally:
            self._delivering = None

    def adopt_sender(self) -> None:
        """The datagram being delivered held valid MAVLink: a ``udpin`` link answers its
        sender from now on (called from within ``on_data``)."""
        if self.endpoint.kind == "udpin" and self._delivering is not None:
            self.peer = self._delivering

    def send(self, data: bytes) -> bool:
        if self._transport is None or self.peer is None:
            self.unsent += 1
            return False
        self._transport.sendto(data, self.peer)
        return True

    async def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None


class TcpTransport:
    """``tcp:HOST:PORT`` as a client that keeps reconnecting."""

    datagrams = False

    def __init__(self, endpoint: Endpoint, on_data: OnData) -> None:
        self.endpoint = endpoint
        self.on_data = on_data
        self.unsent = 0
        self.local: tuple[str, int] | None = None
        self._writer: asyncio.StreamWriter | None = None
        self._task: asyncio.Task[None] | None = None

    async def open(self) -> None:
        self._task = asyncio.create_task(self._run(), name=f"tcp {self.endpoint}")

    async def _run(self) -> None:
        while True:
            try:
                reader, writer = await asyncio.open_connection(self.endpoint.host,
                                                               self.endpoint.port)
            except OSError:
                await asyncio.sleep(TCP_RETRY_S)
                continue
            self._writer = writer
            self.local = writer.get_extra_info("sockname")[:2]
            try:
                while data := await reader.read(65536):
                    self.on_data(data)
            except OSError:
                pass
            finally:
                self._writer = None
                writer.close()
            await asyncio.sleep(TCP_RETRY_S)

    def send(self, data: bytes) -> bool:
        if self._writer is None or self._writer.is_closing():
            self.unsent += 1
            return False
        self._writer.write(data)
        return True

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None


class MemoryPipe:
    """Datagrams between a ground station's link and a far side in the same event loop.

    The far side sends with ``to_ground(data)``: the ground's transport gets it on the next
    turn of the loop, as from a socket. What the ground sends waits in ``from_ground`` until
    the far side takes it (``take``), as in a socket's buffer, unless the far side set
    ``on_ground_data``, which is then called on the next turn of the loop instead."""

    def __init__(self, loop: asyncio.AbstractEventLoop | None = None) -> None:
        self.loop = loop
        self.from_ground: deque[bytes] = deque()
        self.on_ground_data: OnData | None = None
        self._ground: OnData | None = None  # the open transport's callback

    @property
    def ground_open(self) -> bool:
        return self._ground is not None

    def _loop(self) -> asyncio.AbstractEventLoop:
        if self.loop is None:
            self.loop = asyncio.get_running_loop()
        return self.loop

    def to_ground(self, data: bytes) -> None:
        """The far side sends: nobody gets it if the ground has no transport open."""
        if self._ground is not None:
            self._loop().call_soon(self._ground, data)

    def take(self, limit: int = 256) -> list[bytes]:
        """What the ground sent, oldest first (at most ``limit``)."""
        queue = self.from_ground
        out: list[bytes] = []
        while queue and len(out) < limit:
            out.append(queue.popleft())
        return out

    def transport(self, on_data: OnData) -> MemoryTransport:
        """The ground's end (``GroundStation(transports={name: pipe.transport})``)."""
        return MemoryTransport(self, on_data)

    def _from_ground(self, data: bytes) -> None:
        if self.on_ground_data is not None:
            self._loop().call_soon(self.on_ground_data, data)
        else:
            self.from_ground.append(data)


class MemoryTransport:
    """The ground station's end of a ``MemoryPipe``."""

    datagrams = True

    def __init__(self, pipe: MemoryPipe, on_data: OnData) -> None:
        self.pipe = pipe
        self.on_data = on_data
        self.unsent = 0
        self.local: tuple[str, int] | None = None

    async def open(self) -> None:
        self.pipe._ground = self.on_data
        self.local = ("memory", 0)

    def send(self, data: bytes) -> bool:
        if self.pipe._ground is not self.on_data:
            self.unsent += 1
            return False
        self.pipe._from_ground(data)
        return True

    async def close(self) -> None:
        if self.pipe._ground is self.on_data:
            self.pipe._ground = None


Transport = UdpTransport | TcpTransport | MemoryTransport


def make_transport(text: str, on_data: OnData) -> Transport:
    endpoint = parse_connection(text)
    if endpoint.kind == "tcp":
        return TcpTransport(endpoint, on_data)
    return UdpTransport(endpoint, on_data)
