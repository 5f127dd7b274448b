"""One SITL per (system id, ground port): a second that would talk as the same vehicle to the
same ground station refuses to start.

The vehicle is the UDP client, as in ArduPilot's and PX4's SITL: its own sockets are on free
ports, and it sends each link to a ground port (14550 + 10 I, 14551 + 10 I, 14540 + I). So
two SITLs started on one ``--instance`` bind without a conflict, and a ground station would
hear one vehicle with two minds. The ground ports stay the ground station's to listen on (a
SITL must not bind them: MAVProxy, MAVSDK and QGroundControl listen there), so each SITL
instead *claims* the pairs (sysid, ground address) it will send as, one per link, before it
opens anything: a claim is an abstract-namespace Unix socket (Linux: no file, released by
the kernel when the process ends, however it ends), or, elsewhere, a lock held on a file in
the temporary directory. Different sysids may share a ground port (several vehicles, one
ground station) and the same sysid may go to different ground ports (tests on free ports).
"""

from __future__ import annotations

import os
import socket
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import IO

from firmware_sim.sitl.udp import Address


class ClaimTakenError(OSError):
    """Another running SITL already sends as this sysid to this ground address."""

    def __init__(self, link: str, sysid: int, ground: Address) -> None:
        self.link, self.sysid, self.ground = link, sysid, ground
        super().__init__(f"{link}: another SITL already sends as sysid {sysid} to {ground}")


def _name(sysid: int, ground: Address) -> str:
    return f"amphib-sitl/sysid-{sysid}/{ground.host}:{ground.port}"


class Claims:
    """The claims one SITL holds; ``release`` (or the process ending) gives them back."""

    def __init__(self) -> None:
        self._held: list[socket.socket | IO[bytes]] = []

    @classmethod
    def take(cls, sysid: int, grounds: Iterable[tuple[str, Address]]) -> Claims:
        """Claim (sysid, ground) for each (link, ground address); ``ClaimTakenError`` naming
        the first that is taken, with nothing held."""
        claims = cls()
        try:
            seen: set[Address] = set()
            for link, ground in grounds:
                if ground in seen:  # two links to one port (--out): one claim covers both
                    continue
                seen.add(ground)
                claims._held.append(_claim(link, sysid, ground))
        except BaseException:
            claims.release()
            raise
        return claims

    def release(self) -> None:
        for held in self._held:
            held.close()
        self._held = []


def _claim(link: str, sysid: int, ground: Address) -> socket.socket | IO[bytes]:
    if sys.platform.startswith("linux"):
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            sock.bind("\0" + _name(sysid, ground))  # the abstract namespace: no file
        except OSError:
            sock.close()
            raise ClaimTakenError(link, sysid, ground) from None
        return sock
    import fcntl  # POSIX elsewhere (macOS): a lock the kernel drops with the process

    directory = Path(tempfile.gettempdir()) / "amphib-sitl-claims"
    directory.mkdir(exist_ok=True)
    path = directory / (_name(sysid, ground).replace("/", "_").replace(":", "_") + ".lock")
    handle = open(path, "ab")  # noqa: SIM115  # held open for the SITL's life
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        raise ClaimTakenError(link, sysid, ground) from None
    os.set_inheritable(handle.fileno(), False)
    return handle
