"""The UDP adapter of ``amphib-link relay``: two sockets around a ``RelayCore``.

Connection strings, as pymavlink's:

- ``udpin:HOST:PORT`` listens on HOST:PORT and replies to whoever sent last (the vehicle
  side's usual form: a SITL is the UDP client and sends its telemetry there);
- ``udpout:HOST:PORT`` sends to HOST:PORT from an ephemeral port and accepts what comes back
  (the ground side's usual form: the GCS listens on 14550);
- ``udp:HOST:PORT`` is ``udpin``, as in pymavlink.

HOST is an IPv4 address or a name that resolves to one.

So ``--vehicle udpin:127.0.0.1:14540 --ground udpout:127.0.0.1:14550`` puts the relay between a
vehicle that sends to 14540 and a GCS listening on 14550.

The loop is ``select`` over both sockets (microsecond timeouts, so a datagram leaves when the
model says, not at the next millisecond), draining each readable socket without blocking
before it asks the core what fell due. Time is ``time.monotonic`` from the start.
"""

from __future__ import annotations

import contextlib
import ipaddress
import math
import select
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from link_models.relay import RelayCore

Mode = Literal["udpin", "udpout"]
_MODES: dict[str, Mode] = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout"}
RECV_BYTES = 65535
BATCH = 256  # datagrams read from one socket before the core is polled
MAX_WAIT_S = 0.5  # the longest select sleep (checks the stop condition)
SOCKET_BUFFER_BYTES = 4 << 20
PR_SET_TIMERSLACK = 29  # linux/prctl.h


class EndpointError(ValueError):
    """A connection string or socket the relay cannot use; the message says why."""


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string."""

    mode: Mode
    host: str
    port: int

    @classmethod
    def parse(cls, text: str) -> Endpoint:
        parts = text.split(":")
        if len(parts) != 3 or parts[0] not in _MODES:
            raise EndpointError(f"{text!r}: expected udpin:HOST:PORT, udpout:HOST:PORT or "
                                "udp:HOST:PORT")
        mode, host, port_text = parts
        if not host:
            raise EndpointError(f"{text!r}: the host is empty")
        try:
            port = int(port_text)
        except ValueError:
            raise EndpointError(f"{text!r}: port {port_text!r} is not a number") from None
        low = 0 if _MODES[mode] == "udpin" else 1
        if not low <= port <= 65535:
            raise EndpointError(f"{text!r}: port {port} is outside {low}..65535")
        return cls(_MODES[mode], host, port)

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


@dataclass
class SideStats:
    received: int = 0
    sent: int = 0
    unsent: int = 0  # no peer address yet, or the socket refused it


@dataclass
class _Side:
    name: str
    endpoint: Endpoint
    sock: socket.socket
    peer: tuple[str, int] | None
    stats: SideStats = field(default_factory=SideStats)


def tighten_timer_slack(slack_ns: int = 1000) -> bool:
    """Ask Linux to wake this thread within ``slack_ns`` of its timeouts (the default slack
    is 50 µs, which with a virtual machine's timer latency made the relay's ``select`` wake
    about 110 µs late instead of about 50). Best effort: False where it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        status: int = libc.prctl(PR_SET_TIMERSLACK, slack_ns, 0, 0, 0)
        return status == 0
    except (OSError, AttributeError):
        return False


def _open(name: str, ep: Endpoint) -> _Side:
    try:
        infos = socket.getaddrinfo(ep.host, ep.port, socket.AF_INET, socket.SOCK_DGRAM)
    except OSError as exc:
        raise EndpointError(f"{name} {ep}: cannot resolve {ep.host!r}: "
                            f"{exc.strerror or exc}") from None
    family, _, _, _, address = infos[0]
    host, port = address[0], address[1]
    if not (isinstance(host, str) and isinstance(port, int)):  # AF_INET: always (host, port)
        raise EndpointError(f"{name} {ep}: {ep.host!r} resolved to {address!r}, not an IPv4 "
                            "address and port")
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
            with contextlib.suppress(OSError):  # the kernel caps it; the default works too
                sock.setsockopt(socket.SOL_SOCKET, opt, SOCKET_BUFFER_BYTES)
        if ep.mode == "udpin":
            sock.bind(address)
            peer = None
        else:
            # The ephemeral source on loopback when the peer is there; all interfaces only
            # for a peer the user put elsewhere.
            loopback = ipaddress.ip_address(host).is_loopback
            sock.bind(("127.0.0.1" if loopback else "0.0.0.0", 0))
            peer = (host, port)
        sock.setblocking(False)
    except OSError as exc:
        sock.close()
        what = "listen on" if ep.mode == "udpin" else "open a socket for"
        raise EndpointError(f"{name} {ep}: cannot {what} {ep.host}:{ep.port}: "
                            f"{exc.strerror or exc}") from None
    return _Side(name, ep, sock, peer)


class UdpRelay:
    """A ``RelayCore`` on two UDP sockets. ``run()`` until ``stop()`` (from another thread or
    a signal handler) or for ``duration_s``; ``step()`` does one round."""

    def __init__(self, core: RelayCore, vehicle: Endpoint | str, ground: Endpoint | str, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.core = core
        v = vehicle if isinstance(vehicle, Endpoint) else Endpoint.parse(vehicle)
        g = ground if isinstance(ground, Endpoint) else Endpoint.parse(ground)
        self.vehicle = _open("vehicle", v)
        try:
            self.ground = _open("ground", g)
        except EndpointError:
            self.vehicle.sock.close()
            raise
        self._clock = clock
        self._t0 = clock()
        self._stop = False
        self._fds = [self.vehicle.sock, self.ground.sock]

    @property
    def vehicle_address(self) -> tuple[str, int]:
        """Where the relay's vehicle-side socket is bound."""
        bound: tuple[str, int] = self.vehicle.sock.getsockname()[:2]  # an AF_INET socket
        return bound

    @property
    def ground_address(self) -> tuple[str, int]:
        bound: tuple[str, int] = self.ground.sock.getsockname()[:2]
        return bound

    def now(self) -> float:
        """Seconds since the relay started (the core's time)."""
        return self._clock() - self._t0

    def stop(self) -> None:
        self._stop = True

    def close(self) -> None:
        self.vehicle.sock.close()
        self.ground.sock.close()

    def __enter__(self) -> UdpRelay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run(self, duration_s: float | None = None) -> None:
        end = math.inf if duration_s is None else self.now() + duration_s
        tighten_timer_slack()
        self._stop = False
        while not self._stop and self.now() < end:
            self.step(MAX_WAIT_S if duration_s is None else min(MAX_WAIT_S, end - self.now()))

    def step(self, max_wait_s: float = MAX_WAIT_S) -> None:
        """Wait for traffic or the next delivery (at most ``max_wait_s``), read what came,
        send what fell due."""
        core = self.core
        wait = core.next_event_s() - self.now()
        if wait > max_wait_s:
            wait = max_wait_s
        # Something due: look at both sockets without sleeping.
        readable = select.select(self._fds, (), (), wait)[0] if wait > 0.0 else self._fds
        if readable:
            if self.vehicle.sock in readable:
                self._drain(self.vehicle, core.from_vehicle)
            if self.ground.sock in readable:
                self._drain(self.ground, core.from_ground)
        to_ground, to_vehicle = core.poll(self.now())
        if to_ground:
            self._send(self.ground, to_ground)
        if to_vehicle:
            self._send(self.vehicle, to_vehicle)

    def _drain(self, side: _Side, feed: Callable[[bytes, float], None]) -> None:
        recv = side.sock.recvfrom
        clock, t0 = self._clock, self._t0
        learn = side.endpoint.mode == "udpin"
        n = 0
        addr = None
        try:
            while n < BATCH:
                data, addr = recv(RECV_BYTES)
                n += 1
                feed(data, clock() - t0)
        except BlockingIOError:
            pass
        except OSError:
            pass  # an ICMP error surfaced on the socket: nothing to read
        if n:
            side.stats.received += n
            if learn and addr is not None:
                side.peer = addr[:2]

    def _send(self, side: _Side, datagrams: list[bytes]) -> None:
        peer = side.peer
        st = side.stats
        if peer is None:
            st.unsent += len(datagrams)
            return
        send = side.sock.sendto
        for d in datagrams:
            try:
                send(d, peer)
            except OSError:
                st.unsent += 1
            else:
                st.sent += 1



def _numbers(option: str, text: str, names: tuple[str, ...], least: int) -> list[float]:
    parts = [p.strip() for p in text.split(",")]
    if not least <= len(parts) <= len(names):
        want = ",".join(names[:least]) + "".join(f"[,{n}]" for n in names[least:])
        raise EndpointError(f"{option} {text!r}: expected {want}")
    values = []
    for name, part in zip(names, parts, strict=False):
        try:
            v = float(part)
        except ValueError:
            raise EndpointError(f"{option} {text!r}: {name} {part!r} is not a number") from None
        if not math.isfinite(v):
            raise EndpointError(f"{option} {text!r}: {name} must be finite")
        values.append(v)
    return values


def open_relay(*, band: str, vehicle: str, ground: str, water: str = "fresh", seed: int = 0,
               ground_antenna: str | None = None, home: str | None = None,
               radio_status: bool = False) -> UdpRelay:
    """A ``UdpRelay`` from the command line's strings; ``EndpointError`` says which option is
    wrong and why (nothing is left open)."""
    from link_models.bands import UnknownBandError
    from link_models.bands import band as get_band
    from link_models.budget import GroundAntenna
    from link_models.media import UnknownMediumError
    from link_models.media import medium as get_medium

    try:
        b = get_band(band)
    except UnknownBandError as exc:
        raise EndpointError(f"--band: {exc}") from None
    try:
        m = get_medium(water)
    except UnknownMediumError as exc:
        raise EndpointError(f"--water: {exc}") from None
    antenna = None
    if ground_antenna is not None:
        n, e, h = _numbers("--ground-antenna", ground_antenna, ("N", "E", "HEIGHT"), 3)
        try:
            antenna = GroundAntenna(n, e, h)
        except ValueError as exc:
            raise EndpointError(f"--ground-antenna {ground_antenna!r}: {exc}") from None
    home_ll = None
    if home is not None:
        lat, lon = _numbers("--home", home, ("LAT", "LON", "ALT", "HDG"), 2)[:2]
        from world.geo import Home
        try:
            Home(lat, lon, 0.0)
        except ValueError as exc:
            raise EndpointError(f"--home {home!r}: {exc}") from None
        home_ll = (lat, lon)
    if seed < 0:
        raise EndpointError(f"--seed must be >= 0, got {seed}")
    try:
        v = Endpoint.parse(vehicle)
    except EndpointError as exc:
        raise EndpointError(f"--vehicle {exc}") from None
    try:
        g = Endpoint.parse(ground)
    except EndpointError as exc:
        raise EndpointError(f"--ground {exc}") from None
    core = RelayCore(b, seed, water=m, ground=antenna, home=home_ll,
                     radio_status_interval_s=1.0 if radio_status else None)
    return UdpRelay(core, v, g)


class _SignalledError(Exception):
    pass


def serve(relay: UdpRelay) -> int:
    """Run ``relay`` until SIGINT or SIGTERM: a start-up line and a closing summary on
    stderr. The command line's main loop."""
    import json
    import signal

    def on_signal(signum: int, frame: object) -> None:
        raise _SignalledError

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    core = relay.core
    vh, vp = relay.vehicle_address
    print(f"amphib-link relay: {core.band.name} (water {core.channel.medium.name}), vehicle "
          f"{relay.vehicle.endpoint} (bound {vh}:{vp}) <-> ground {relay.ground.endpoint}"
          f"{'; RADIO_STATUS on' if core.channel.radio_status_interval_s else ''}",
          file=sys.stderr, flush=True)
    try:
        relay.run()
    except _SignalledError:
        pass
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        relay.close()
    summary = core.stats()
    summary["vehicle_side"] = relay.vehicle.stats.__dict__
    summary["ground_side"] = relay.ground.stats.__dict__
    print(f"amphib-link relay: stopped; {json.dumps(summary)}", file=sys.stderr, flush=True)
    return 0


__all__ = ["Endpoint", "EndpointError", "UdpRelay", "open_relay", "serve"]
