"""Testing helpers shipped with the package: a SITL as a real subprocess on free ports.

    with SitlProcess(tmp_path, speedup=10) as sitl:
        port = sitl.ground_port("wired")   # listen here (udpin) to talk to the vehicle

The vehicle is the UDP client: it sends each link to a ground port on 127.0.0.1 that this
helper picks free; the test (or MAVProxy, MAVSDK, pymavlink) listens there. Its zenoh
simulation plane listens on a free TCP port too (``zenoh_endpoint``; connect a session there,
or use ``fault_client()``). Everything is on loopback. It knows the SITL is up, and where the
vehicle's own sockets are, from the SITL's ready file (``--ready-file``, ``readiness``), not
from its log. Teardown sends SIGTERM, waits, then kills. A SITL started with
``--zenoh-users`` wants a login: give ``zenoh_auth`` (a
``link_models.zenoh_session.PlaneAuth`` with ``user`` and ``password``), which
``open_zenoh()`` uses.

``FleetProcess(state_dir, n)`` starts ``amphib-sitl --fleet n`` on ``n`` free consecutive
instances (``free_instances``): a fleet's vehicles use their instances' own ports, so it
cannot be moved to free ports with ``--out`` as a single SITL is.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING

from firmware_sim.sitl import ready_file
from firmware_sim.sitl.ready_file import Readiness
from protocols.vocabulary import LINKS

if TYPE_CHECKING:
    import zenoh

    from link_models.zenoh_session import PlaneAuth



def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class MemoryPort:
    """A vehicle endpoint's datagram port in memory (``firmware_sim.sitl.udp.DatagramPort``),
    for an in-process ``Sitl`` in a test: put datagrams in ``inbox`` (bytes, from
    ``default_peer``, or ``(bytes, sender)``); what the vehicle sends collects in ``sent``,
    to whichever peers it was meant for."""

    def __init__(self, name: str, default_peer: tuple[str, int] = ("ground", 0)) -> None:
        from firmware_sim.sitl.udp import Address

        self.name = name
        self.default_peer = default_peer
        self.local_address = Address("memory", 0)
        self.inbox: list[bytes | tuple[bytes, tuple[str, int]]] = []
        self.sent: list[bytes] = []

    def receive(self, limit: int = 256) -> list[tuple[bytes, tuple[str, int]]]:
        out, self.inbox = self.inbox[:limit], self.inbox[limit:]
        return [(d, self.default_peer) if isinstance(d, bytes) else d for d in out]

    def send(self, data: bytes, peers: Sequence[tuple[str, int]] = (),
             default: bool = True) -> None:
        self.sent.append(data)

    def close(self) -> None:
        """Nothing to release: what is in ``inbox`` and ``sent`` stays for the test."""


def _stop(proc: subprocess.Popen[str] | None, reader: threading.Thread | None,
          timeout_s: float, sig: int) -> int | None:
    """Stop a SITL process: ``sig``, then SIGKILL after ``timeout_s``; its log reader joined,
    its stderr closed; the exit code (None if it never started)."""
    if proc is None:
        return None
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout_s)
    if reader is not None:
        reader.join(timeout_s)
    if proc.stderr is not None:
        proc.stderr.close()
    return proc.returncode


class SitlProcess:
    """``amphib-sitl`` started as ``python -m firmware_sim`` with its own ports and state."""

    def __init__(self, state_dir: Path, *, speedup: float = 1.0, sysid: int = 1, seed: int = 0,
                 extra_args: tuple[str, ...] = (), start_timeout_s: float = 60.0,
                 zenoh: bool = True, zenoh_auth: PlaneAuth | None = None) -> None:
        self.state_dir = Path(state_dir)
        self.speedup = speedup
        self.sysid = sysid
        self.ports = {link: free_udp_port() for link in LINKS}
        self.args = [sys.executable, "-m", "firmware_sim", "--sysid", str(sysid),
                     "--speedup", "max" if speedup == float("inf") else str(speedup),
                     "--seed", str(seed), "--state-dir", str(self.state_dir)]
        for link, port in self.ports.items():
            self.args += ["--out", f"{link}=127.0.0.1:{port}"]
        self.zenoh_auth = zenoh_auth
        self.zenoh_port = free_tcp_port() if zenoh else None
        self.args += ["--zenoh-listen", self.zenoh_endpoint] if zenoh else ["--no-zenoh"]
        self.ready_path = self.state_dir / "ready.json"
        self.args += ["--ready-file", str(self.ready_path), *extra_args]
        self.readiness: Readiness | None = None
        self.start_timeout_s = start_timeout_s
        self.proc: subprocess.Popen[str] | None = None
        self.log_lines: list[str] = []
        self._reader: threading.Thread | None = None

    def vehicle_address(self, link: str) -> tuple[str, int]:
        """The vehicle's own socket for ``link`` (from its ready file)."""
        if self.readiness is None or link not in self.readiness.vehicle:
            raise LookupError(f"no address for {link}: the SITL has not said it is ready")
        return self.readiness.vehicle[link]

    @property
    def zenoh_endpoint(self) -> str:
        """Where its simulation plane listens (connect a zenoh session here)."""
        if self.zenoh_port is None:
            raise LookupError("this SITL runs without its zenoh plane")
        return f"tcp/127.0.0.1:{self.zenoh_port}"

    def open_zenoh(self, auth: PlaneAuth | None = None) -> zenoh.Session:
        """A loopback zenoh session connected to this SITL (close it when done), logged in
        with ``auth`` (default ``zenoh_auth``)."""
        from link_models.zenoh_session import open_session, wait_for_peer

        session = open_session(connect=[self.zenoh_endpoint],
                               auth=self.zenoh_auth if auth is None else auth)
        if not wait_for_peer(session, 15.0):
            session.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves it unannotated
            alive = self.proc is not None and self.proc.poll() is None
            raise RuntimeError(f"the SITL's zenoh plane at {self.zenoh_endpoint} did not answer "
                               f"(SITL {'running' if alive else 'exited'}): "
                               + " | ".join(self.log_lines[-5:]))
        return session

    def ground_port(self, link: str) -> int:
        """The port the vehicle sends ``link`` to (listen there)."""
        return self.ports[link]

    def links(self, *names: str) -> dict[str, str]:
        """Connection strings for a ground station (``GroundStation(sitl.links("2g4",
        "40m"))``): ``udpin:`` on the ground ports of ``names`` (default all three)."""
        return {n: f"udpin:127.0.0.1:{self.ports[n]}" for n in (names or LINKS)}

    def start(self) -> SitlProcess:
        """Start it and wait for its ready file (``firmware_sim.sitl.ready_file``), reading its
        log meanwhile so a chatty SITL never blocks on a full pipe."""
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.state_dir.mkdir(parents=True, exist_ok=True)
        self.ready_path.unlink(missing_ok=True)
        self.proc = subprocess.Popen(self.args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True, env=env)

        def drain(stream: IO[str]) -> None:
            for line in stream:
                self.log_lines.append(line.rstrip())

        self._reader = threading.Thread(target=drain, args=(self.proc.stderr,), daemon=True)
        self._reader.start()
        deadline = time.monotonic() + self.start_timeout_s  # a bound on a hung start
        while self.proc.poll() is None and time.monotonic() < deadline:
            self.readiness = ready_file.read(self.ready_path)
            if self.readiness is not None:
                return self
            time.sleep(0.02)
        code = self.proc.poll()
        self.stop()
        raise RuntimeError(f"SITL did not start (exit {code}): " + " | ".join(self.log_lines))

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGTERM, then SIGKILL after ``timeout_s``; returns the exit code."""
        return _stop(self.proc, self._reader, timeout_s, signal.SIGTERM)

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()


def free_instances(n: int, *, tries: int = 200) -> int:
    """The first of ``n`` consecutive instances (1-99) whose every ground port (UDP) and zenoh
    endpoint (TCP) on 127.0.0.1 is free right now and whose claims no SITL holds: where a
    fleet can run its instances' default ports. Candidates are drawn at random (never 0, the
    default a user runs), so parallel test runs seldom probe the same block; a run that loses
    the race anyway fails to start (busy) and ``FleetProcess`` tries another block."""
    import random

    from firmware_sim.sitl.claims import Claims, ClaimTakenError
    from firmware_sim.sitl.udp import Address
    from link_models.zenoh_session import ZENOH_BASE_PORT
    from protocols.vocabulary import ground_port

    if not 1 <= n <= 99:
        raise ValueError(f"no block of {n} instances within 1-99")
    rng = random.Random()
    for _ in range(tries):
        first = rng.randint(1, 100 - n)
        held: list[socket.socket | Claims] = []
        try:
            for instance in range(first, first + n):
                for link in LINKS:
                    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                    held.append(udp)
                    udp.bind(("127.0.0.1", ground_port(link, instance)))
                tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                held.append(tcp)
                tcp.bind(("127.0.0.1", ZENOH_BASE_PORT + instance))
                held.append(Claims.take(1 + instance, (
                    (link, Address("127.0.0.1", ground_port(link, instance)))
                    for link in LINKS)))
            return first
        except (OSError, ClaimTakenError):
            continue
        finally:
            for each in held:
                each.close() if isinstance(each, socket.socket) else each.release()
    raise RuntimeError(f"no {n} consecutive free instances found in {tries} tries")


class FleetProcess:
    """``amphib-sitl --fleet N`` as ``python -m firmware_sim`` on ``n`` free consecutive
    instances (``free_instances``): vehicle k is instance ``instance + k``, sysid
    ``1 + instance + k``, on that instance's default ground ports and zenoh endpoint. The ready
    file's ``fleet`` says where each vehicle's sockets are (``vehicles``)."""

    def __init__(self, state_dir: Path, n: int, *, speedup: float = 1.0, seed: int = 0,
                 extra_args: tuple[str, ...] = (), start_timeout_s: float = 60.0,
                 zenoh: bool = True, attempts: int = 3) -> None:
        self.state_dir = Path(state_dir)
        self.n, self.speedup, self.seed = n, speedup, seed
        self.extra_args = (*extra_args, *(() if zenoh else ("--no-zenoh",)))
        self.start_timeout_s = start_timeout_s
        self.attempts = attempts
        self.ready_path = self.state_dir / "ready.json"
        self.instance = -1  # chosen by start()
        self.args: list[str] = []
        self.readiness: Readiness | None = None
        self.proc: subprocess.Popen[str] | None = None
        self.log_lines: list[str] = []
        self._reader: threading.Thread | None = None

    @property
    def vehicles(self) -> tuple[Readiness, ...]:
        """Each vehicle's part of the ready file, in order."""
        if self.readiness is None or self.readiness.fleet is None:
            raise LookupError("the fleet has not said it is ready")
        return self.readiness.fleet

    def sysid(self, k: int) -> int:
        return 1 + self.instance + k

    def links(self, k: int, *names: str) -> dict[str, str]:
        """Connection strings for a ground station of vehicle ``k`` (its instance's ports)."""
        from protocols.vocabulary import ground_port

        return {n: f"udpin:127.0.0.1:{ground_port(n, self.instance + k)}"
                for n in (names or LINKS)}

    def start(self) -> FleetProcess:
        """Start it on free instances and wait for its ready file; a block taken meanwhile
        by someone else (exit 2, busy) is given up for another, ``attempts`` times."""
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.state_dir.mkdir(parents=True, exist_ok=True)
        for _ in range(self.attempts):
            self.instance = free_instances(self.n)
            self.args = [sys.executable, "-m", "firmware_sim", "--fleet", str(self.n),
                         "--instance", str(self.instance),
                         "--speedup", "max" if self.speedup == float("inf")
                         else str(self.speedup), "--seed", str(self.seed),
                         "--state-dir", str(self.state_dir), "--ready-file",
                         str(self.ready_path), *self.extra_args]
            self.ready_path.unlink(missing_ok=True)
            self.log_lines = []
            self.proc = subprocess.Popen(self.args, stdout=subprocess.DEVNULL,
                                         stderr=subprocess.PIPE, text=True, env=env)
            lines = self.log_lines

            def drain(stream: IO[str], into: list[str] = lines) -> None:
                for line in stream:
                    into.append(line.rstrip())

            self._reader = threading.Thread(target=drain, args=(self.proc.stderr,),
                                            daemon=True)
            self._reader.start()
            deadline = time.monotonic() + self.start_timeout_s
            while self.proc.poll() is None and time.monotonic() < deadline:
                self.readiness = ready_file.read(self.ready_path)
                if self.readiness is not None:
                    return self
                time.sleep(0.02)
            code = self.proc.poll()
            self.stop()
            if code == 2 and any("is busy" in line for line in self.log_lines):
                continue
            raise RuntimeError(f"fleet did not start (exit {code}): "
                               + " | ".join(self.log_lines))
        raise RuntimeError(f"fleet did not start: busy instances {self.attempts} times")

    def stop(self, timeout_s: float = 10.0, sig: int = signal.SIGTERM) -> int | None:
        """``sig``, then SIGKILL after ``timeout_s``; returns the exit code."""
        return _stop(self.proc, self._reader, timeout_s, sig)

    def __enter__(self) -> FleetProcess:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()
