"""Running a ``Sitl`` against the wall clock: pacing at the speedup, lag reports, signals.

This is the only place the SITL reads the wall clock; everything it calls takes the time.
"""

from __future__ import annotations

import math
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from firmware_sim.sitl import console, ready_file
from firmware_sim.sitl.pacing import SLOW_FRACTION, Pacer
from firmware_sim.sitl.udp import Address, PortInUseError
from firmware_sim.sitl.vehicle import Sitl, SitlConfig, build_sitl
from protocols.base import mavlink
from protocols.command import statustext_message
from world import site

if TYPE_CHECKING:
    from firmware_sim.sitl.zenoh_plane import ZenohPlane


def describe(sitl: Sitl) -> str:
    """One line naming the endpoints, for the log (tests read the local ports from it)."""
    parts = []
    for name, ep in sitl.endpoints.items():
        peer = ep.port.default_peer
        parts.append(f"{name} {ep.port.local_address} -> {peer[0]}:{peer[1]}")
    speed = "max" if math.isinf(sitl.config.speedup) else f"{sitl.config.speedup:g}x"
    return f"sysid {sitl.config.sysid}, speedup {speed}: " + ", ".join(parts)


def open_plane(sitl: Sitl, log: Callable[[str], None],
               warn: Callable[[str], None] | None = None) -> ZenohPlane | None:
    """The zenoh simulation plane, or None when it is off. A listen endpoint given with
    ``--zenoh-listen`` that is taken is an error (``PortInUseError``); the default instance
    endpoint taken (another SITL on the same instance) is a warning and no plane."""
    config = sitl.config
    if not config.zenoh:
        return None
    import zenoh

    from firmware_sim.sitl.zenoh_plane import ZenohPlane

    listen = config.zenoh_endpoints()
    try:
        plane = ZenohPlane.open(sitl, listen, config.zenoh_connect, auth=config.zenoh_auth)
    except zenoh.ZError as exc:
        where = ", ".join(listen)
        reason = "in use" if "in use" in str(exc) else str(exc).split(" at /")[0]
        if config.zenoh_listen is not None:
            raise PortInUseError(98, f"zenoh: cannot listen on {where}: {reason}") from None
        (warn or log)(f"zenoh: cannot listen on {where} ({reason}; another SITL on instance "
            f"{config.instance}?): simulation plane off; use --instance or --zenoh-listen")
        return None
    log(f"zenoh: listening on {', '.join(listen)}"
        + (f", connected to {', '.join(config.zenoh_connect)}" if config.zenoh_connect else "")
        + f"; keys amphib/{config.sysid}/...; {_access(config)}")
    return plane


def _access(config: SitlConfig) -> str:
    """Who may use the plane, for the log line."""
    auth = config.zenoh_auth
    if auth is None or auth.users_file is None:
        return "open to whoever reaches it" if auth is None or auth.config_file is None \
            else f"access as {auth.config_file} says"
    faults = ", ".join(auth.operators) if auth.operators else "every user"
    return f"users of {auth.users_file} only; faults: {faults}"


def readiness(sitl: Sitl, plane: ZenohPlane | None) -> ready_file.Readiness:
    """What the ready file says of ``sitl`` (``firmware_sim.sitl.ready_file``)."""
    config = sitl.config
    return ready_file.Readiness(
        pid=os.getpid(), sysid=config.sysid, instance=config.instance, speedup=config.speedup,
        vehicle={n: _pair(ep.port.local_address) for n, ep in sitl.endpoints.items()},
        ground={n: _pair(ep.port.default_peer) for n, ep in sitl.endpoints.items()},
        zenoh=config.zenoh_endpoints() if plane is not None else None)


def _pair(address: Address | tuple[str, int]) -> tuple[str, int]:
    """A socket address as (host, port), whether a tuple or an ``Address``."""
    if isinstance(address, Address):
        return address.host, address.port
    return str(address[0]), int(address[1])


def run(config: SitlConfig, duration_s: float | None = None,
        log: Callable[[str], None] = console.info,
        warn: Callable[[str], None] = console.warning, ready: Path | None = None) -> int:
    """Run until SIGINT/SIGTERM or ``duration_s`` of simulated time; returns the exit code.
    ``log`` takes the running log's lines, ``warn`` its warnings (``console``: stderr);
    ``ready``: the ready file to write once up and remove at the end (``ready_file``)."""
    sitl = build_sitl(config, wall_epoch_us=time.time_ns() // 1000, log=log)
    stop = False

    def request_stop(_signum: int, _frame: FrameType | None) -> None:
        nonlocal stop
        stop = True

    later: list[tuple[Callable[[str], None], str]] = []  # after the endpoints line
    try:
        plane = open_plane(sitl, lambda line: later.append((log, line)),
                           lambda line: later.append((warn, line)))
    except BaseException:
        sitl.close()
        raise
    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    log(describe(sitl))  # first: firmware_sim.testing and users read the ports from it
    log(site.describe(sitl.world, config.home))
    console.debug(f"claimed: sysid {config.sysid} to " + ", ".join(
        f"{link} {config.ground_address(link)}" for link in sitl.endpoints))
    console.debug("state dir: " + (str(config.state_dir) if config.state_dir else "none"))
    for say, line in later:
        say(line)
    pacer = Pacer(config.speedup, time.monotonic())
    if math.isfinite(config.speedup):
        console.debug(f"pacing at {config.speedup:g}x: slow below {SLOW_FRACTION:.0%} of it "
                      f"over {pacer.window_s:g} s of wall time")
    try:
        if ready is not None:
            ready_file.write(ready, readiness(sitl, plane))
        while not stop and (duration_s is None or sitl.time_s < duration_s):
            sitl.observe_wall_clock(time.time_ns() // 1000)  # the signing timestamp's floor
            sitl.advance()
            if plane is not None:
                plane.service(sitl.time_s)
            lag = pacer.check(sitl.time_s, time.monotonic())
            if lag is not None:
                text = lag.message(config.speedup)
                warn(text)
                sitl.broadcast([statustext_message(text, mavlink.MAV_SEVERITY_WARNING)])
            wait = pacer.wait_s(sitl.time_s, time.monotonic())
            if wait > 0.0:
                time.sleep(wait)
    finally:
        if ready is not None:
            ready.unlink(missing_ok=True)
        for s, handler in previous.items():
            signal.signal(s, handler)
        if plane is not None:
            plane.close()
        sitl.close()
    log(f"stopped at {sitl.time_s:.1f} s simulated")
    return 0
