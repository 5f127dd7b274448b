"""Running ``Sitl``s against the wall clock: pacing at the speedup, lag reports, signals. A
single SITL is the fleet of one (``run_fleet``).

This is the only place the SITL reads the wall clock; everything it calls takes the time.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from firmware_sim.sitl import console, ready_file
from firmware_sim.sitl.fleet import build_fleet
from firmware_sim.sitl.pacing import SLOW_FRACTION, Pacer
from firmware_sim.sitl.udp import Address, PortInUseError
from firmware_sim.sitl.vehicle import Sitl, SitlConfig, build_sitl
from protocols.base import mavlink
from protocols.command import statustext_message
from world import site

if TYPE_CHECKING:
    import zenoh

    from firmware_sim.sitl.zenoh_plane import ZenohPlane


def describe(sitl: Sitl) -> str:
    """One line naming the endpoints, for the log (tests read the local ports from it)."""
    parts = []
    for name, ep in sitl.endpoints.items():
        peer = ep.port.default_peer
        parts.append(f"{name} {ep.port.local_address} -> {peer[0]}:{peer[1]}")
    speed = "max" if math.isinf(sitl.config.speedup) else f"{sitl.config.speedup:g}x"
    return f"sysid {sitl.config.sysid}, speedup {speed}: " + ", ".join(parts)


class Plane:
    """The simulation plane of every vehicle run here: one zenoh session (a router) and one
    ``ZenohPlane`` per vehicle on it. A fleet shares the session because each vehicle's keys
    are its own (``amphib/<sysid>/...``): one router listening on every vehicle's endpoint
    serves each vehicle where a single SITL of that instance would be, at the cost of one."""

    def __init__(self, session: zenoh.Session, planes: list[ZenohPlane],
                 listen: tuple[str, ...]) -> None:
        self.session, self.planes, self.listen = session, planes, listen

    def service(self, now: float) -> None:
        for plane in self.planes:
            plane.service(now)

    def close(self) -> None:
        for plane in self.planes:
            plane.close()
        self.session.close()  # type: ignore[no-untyped-call]  # zenoh's stub: unannotated


def plane_endpoints(sitls: Sequence[Sitl]) -> tuple[str, ...]:
    """Where the plane of ``sitls`` listens: ``--zenoh-listen``'s endpoints, else each
    vehicle's instance endpoint."""
    config = sitls[0].config
    if config.zenoh_listen is not None:
        return config.zenoh_listen
    return tuple(e for sitl in sitls for e in sitl.config.zenoh_endpoints())


def open_plane(sitls: Sequence[Sitl], log: Callable[[str], None],
               warn: Callable[[str], None] | None = None) -> Plane | None:
    """The zenoh simulation plane of ``sitls`` (``Plane``), or None when it is off. A listen
    endpoint given with ``--zenoh-listen`` that is taken is an error (``PortInUseError``); a
    default instance endpoint taken (another SITL on the same instance) is a warning and no
    plane."""
    config = sitls[0].config
    if not config.zenoh:
        return None
    import zenoh

    from firmware_sim.sitl.zenoh_plane import ZenohPlane
    from link_models.zenoh_session import open_session

    listen = plane_endpoints(sitls)
    try:
        session = open_session(listen=list(listen), connect=list(config.zenoh_connect),
                               mode="router", auth=config.zenoh_auth)
    except zenoh.ZError as exc:
        where = ", ".join(listen)
        reason = "in use" if "in use" in str(exc) else str(exc).split(" at /")[0]
        if config.zenoh_listen is not None:
            raise PortInUseError(98, f"zenoh: cannot listen on {where}: {reason}") from None
        first, last = config.instance, sitls[-1].config.instance
        instances = f"instance {first}" if first == last else f"instances {first}-{last}"
        (warn or log)(f"zenoh: cannot listen on {where} ({reason}; another SITL on "
            f"{instances}?): simulation plane off; use --instance or --zenoh-listen")
        return None
    planes: list[ZenohPlane] = []
    try:
        for sitl in sitls:
            planes.append(ZenohPlane(sitl, session))
    except BaseException:
        for plane in planes:
            plane.close()
        session.close()  # type: ignore[no-untyped-call]
        raise
    sysids = ", ".join(str(s.config.sysid) for s in sitls)
    log(f"zenoh: listening on {', '.join(listen)}"
        + (f", connected to {', '.join(config.zenoh_connect)}" if config.zenoh_connect else "")
        + f"; keys amphib/{sysids if len(sitls) == 1 else '{' + sysids + '}'}/...; "
        + _access(config))
    return Plane(session, planes, listen)


def _access(config: SitlConfig) -> str:
    """Who may use the plane, for the log line."""
    auth = config.zenoh_auth
    if auth is None or auth.users_file is None:
        return "open to whoever reaches it" if auth is None or auth.config_file is None \
            else f"access as {auth.config_file} says"
    faults = ", ".join(auth.operators) if auth.operators else "every user"
    return f"users of {auth.users_file} only; faults: {faults}"


def readiness(sitl: Sitl, plane: Plane | None) -> ready_file.Readiness:
    """What the ready file says of ``sitl`` (``firmware_sim.sitl.ready_file``): its plane's
    endpoints are the whole plane's, its own instance's first."""
    config = sitl.config
    zenoh = None
    if plane is not None:
        own = [e for e in config.zenoh_endpoints() if e in plane.listen]
        zenoh = (*own, *(e for e in plane.listen if e not in own))
    return ready_file.Readiness(
        pid=os.getpid(), sysid=config.sysid, instance=config.instance, speedup=config.speedup,
        vehicle={n: _pair(ep.port.local_address) for n, ep in sitl.endpoints.items()},
        ground={n: _pair(ep.port.default_peer) for n, ep in sitl.endpoints.items()},
        zenoh=zenoh)


def fleet_readiness(sitls: Sequence[Sitl], plane: Plane | None,
                    list_fleet: bool) -> ready_file.Readiness:
    """The ready file of ``sitls``: the first vehicle's, and with ``list_fleet`` every one's."""
    first = readiness(sitls[0], plane)
    if not list_fleet:
        return first
    return dataclasses.replace(first, fleet=tuple(readiness(s, plane) for s in sitls))


def _pair(address: Address | tuple[str, int]) -> tuple[str, int]:
    """A socket address as (host, port), whether a tuple or an ``Address``."""
    if isinstance(address, Address):
        return address.host, address.port
    return str(address[0]), int(address[1])


def run(config: SitlConfig, duration_s: float | None = None,
        log: Callable[[str], None] = console.info,
        warn: Callable[[str], None] = console.warning, ready: Path | None = None,
        fleet: int | None = None) -> int:
    """Run until SIGINT/SIGTERM or ``duration_s`` of simulated time; returns the exit code.
    ``log`` takes the running log's lines, ``warn`` its warnings (``console``: stderr);
    ``ready``: the ready file to write once up and remove at the end (``ready_file``);
    ``fleet``: run that many vehicles, ``config`` being the first (``fleet.build_fleet``),
    and list them all in the ready file; None: the one vehicle of ``config`` as it is."""
    epoch = time.time_ns() // 1000
    if fleet is None:
        sitls = [build_sitl(config, wall_epoch_us=epoch, log=log)]
    else:
        sitls = build_fleet(config, fleet, wall_epoch_us=epoch, log=log)
    return run_fleet(sitls, duration_s, log=log, warn=warn, ready=ready,
                     list_fleet=fleet is not None)


def run_fleet(sitls: Sequence[Sitl], duration_s: float | None = None,
              log: Callable[[str], None] = console.info,
              warn: Callable[[str], None] = console.warning, ready: Path | None = None,
              list_fleet: bool | None = None) -> int:
    """Run the vehicles ``sitls`` (built, e.g. by ``fleet.build_fleet``; all at the speedup
    of the first) together against the wall clock until SIGINT/SIGTERM or ``duration_s`` of
    simulated time, and close them; returns the exit code. Each advances one link period
    (``Sitl.advance``) in turn, so they share one simulated clock; one ``Pacer`` paces them
    and its lag is the process's, reported once in the log and to every vehicle's links.
    ``list_fleet``: list every vehicle in the ready file (default: when there are several)."""
    if not sitls:
        raise ValueError("no vehicle to run")
    config = sitls[0].config
    stop = False

    def request_stop(_signum: int, _frame: FrameType | None) -> None:
        nonlocal stop
        stop = True

    later: list[tuple[Callable[[str], None], str]] = []  # after the endpoints lines
    try:
        plane = open_plane(sitls, lambda line: later.append((log, line)),
                           lambda line: later.append((warn, line)))
    except BaseException:
        for sitl in sitls:
            sitl.close()
        raise
    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    for sitl in sitls:  # first: users read the ports from them
        log(describe(sitl))
    if len(sitls) > 1:
        log(f"fleet of {len(sitls)}: instances {config.instance}-"
            f"{sitls[-1].config.instance}, sysids {config.sysid}-{sitls[-1].config.sysid}, "
            "one simulated clock")
    log(site.describe(sitls[0].world, config.home))
    for sitl in sitls:
        c = sitl.config
        console.debug(f"claimed: sysid {c.sysid} to " + ", ".join(
            f"{link} {c.ground_address(link)}" for link in sitl.endpoints))
        console.debug(f"state dir of sysid {c.sysid}: "
                      + (str(c.state_dir) if c.state_dir else "none"))
    for say, line in later:
        say(line)
    pacer = Pacer(config.speedup, time.monotonic())
    if math.isfinite(config.speedup):
        console.debug(f"pacing at {config.speedup:g}x: slow below {SLOW_FRACTION:.0%} of it "
                      f"over {pacer.window_s:g} s of wall time")
    lead = sitls[0]
    try:
        if ready is not None:
            ready_file.write(ready, fleet_readiness(
                sitls, plane, len(sitls) > 1 if list_fleet is None else list_fleet))
        while not stop and (duration_s is None or lead.time_s < duration_s):
            wall_us = time.time_ns() // 1000
            for sitl in sitls:
                sitl.observe_wall_clock(wall_us)  # the signing timestamp's floor
                sitl.advance()
            if plane is not None:
                plane.service(lead.time_s)
            lag = pacer.check(lead.time_s, time.monotonic())
            if lag is not None:
                text = lag.message(config.speedup)
                warn(text)
                for sitl in sitls:
                    sitl.broadcast([statustext_message(text, mavlink.MAV_SEVERITY_WARNING)])
            wait = pacer.wait_s(lead.time_s, time.monotonic())
            if wait > 0.0:
                time.sleep(wait)
    finally:
        if ready is not None:
            ready.unlink(missing_ok=True)
        for s, handler in previous.items():
            signal.signal(s, handler)
        if plane is not None:
            plane.close()
        for sitl in sitls:
            sitl.close()
    log(f"stopped at {lead.time_s:.1f} s simulated")
    return 0
