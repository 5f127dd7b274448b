"""Lockstep: the vehicle, both radio channels and a ground station in one process, on one
virtual clock, with no sockets and no sleeps, as fast as the CPU allows.

    summary = lockstep.fly_plan(missions.load_ready("bridge_inspection"), seed=3, out=out)

    async def main(ls: lockstep.Lockstep) -> None:
        vehicle = await ls.station.wait_vehicle()
        with ls.faults.blackout("2g4", seconds=5):
            await ls.station.sleep(3.0)
            assert not ls.station.link_states()["2g4"].up
    lockstep.run(main, SitlConfig(seed=3))

How it runs. The event loop is a ``VirtualTimeLoop``: its time is the simulated time. The SITL
(``firmware_sim.sitl.vehicle.Sitl``, the same core ``amphib-sitl`` runs) is a task that, at
each 10 ms service period of simulated time, steps its physics and autopilot to that instant
and services its three endpoints there; its radio endpoints go through the two band channels
(loss, latency, bit rate, faults) as they do over UDP. Each endpoint's port is an in-memory
pipe to the ground station's link of the same name: what the vehicle sends is handed to the
ground station at the simulated time it was sent; what the ground station sends waits in the
pipe for the vehicle's next service, as a datagram waits in a socket. The ground station runs
on the loop's clock (rate 1: simulated seconds), so its heartbeat, link-loss timeout and
retries count simulated seconds.

Guarantees. Nothing reads the wall clock and every random draw comes from the seed, so a run
is event-for-event the same each time with the same configuration, seed and program: the tlogs
are byte-identical. Their stamps are simulated time on a fixed epoch, ``LOCKSTEP_EPOCH_US``
(2020-01-01 00:00:00 UTC is simulated time 0); each tlog opens with a STATUSTEXT from the ground
station that says so, and the vehicle's SYSTEM_TIME counts from the same epoch. A different
seed gives a different flight (sensor noise, fading, losses).

Limits. No zenoh plane (faults go through ``Lockstep.faults``, the same API as the pytest
plugin's ``link_faults``), no real clients (MAVProxy, MAVSDK and QGroundControl need sockets
and beat in wall time: fly those against ``amphib-sitl``), and a wall-clock timeout around
``run`` does not exist: ``max_sim_s`` of simulated time bounds it instead.
"""

from __future__ import annotations

import asyncio
import functools
import math
from collections import deque
from collections.abc import Awaitable, Callable, Iterable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

import missions
from firmware_sim.sitl.fault_requests import LocalFaultClient
from firmware_sim.sitl.persistence import StateDir
from firmware_sim.sitl.udp import Address
from firmware_sim.sitl.vehicle import COMMS_DIVIDER, Sitl, SitlConfig
from gcs.clock import StationClock
from gcs.errors import GcsError
from gcs.sequencer import EventCallback, FlightSummary, Timeouts, fly
from gcs.station import HEARTBEAT_INTERVAL_S, GroundStation
from gcs.transport import MemoryPipe
from gcs.vehicle import ProgressCallback
from gcs.virtual_time import VirtualTimeLoop, run_virtual
from link_models.link_faults import LinkFaults
from protocols.vocabulary import LINKS

T = TypeVar("T")
LOCKSTEP_EPOCH_US = 1_577_836_800_000_000  # 2020-01-01T00:00:00Z: simulated time 0
LOCKSTEP_EPOCH = "2020-01-01T00:00:00Z"
MAX_SIM_S = 3600.0
_GROUND = ("lockstep-ground", 0)


class LockstepError(GcsError):
    """A lockstep run that cannot be set up as asked (the message says what and why)."""


class LockstepTimeoutError(GcsError):
    """The program was still running after ``max_sim_s`` of simulated time."""


class _VehiclePort:
    """The vehicle's end of a link's ``MemoryPipe`` (a ``firmware_sim.sitl.udp.DatagramPort``)."""

    def __init__(self, name: str, pipe: MemoryPipe) -> None:
        self.pipe = pipe
        self.name = name
        self.default_peer = _GROUND
        self.local_address = Address("lockstep-vehicle", 0)
        # Datagrams from senders other than the ground station (``Lockstep.inject``).
        self.others: deque[tuple[bytes, tuple[str, int]]] = deque()

    def receive(self, limit: int = 256) -> list[tuple[bytes, tuple[str, int]]]:
        got = [(data, _GROUND) for data in self.pipe.take(limit)]
        while self.others and len(got) < limit:
            got.append(self.others.popleft())
        return got

    def send(self, data: bytes, peers: Sequence[tuple[str, int]] = (),
             default: bool = True) -> None:
        if default or self.default_peer in peers:
            self.pipe.to_ground(data)  # one ground station at the far end

    def close(self) -> None:
        self.pipe.from_ground.clear()


class Lockstep:
    """One lockstep world: ``sitl`` (the vehicle; its truth in ``sitl.truth()``), ``station``
    (a started ground station holding the links asked for) and ``faults`` (link faults on
    the vehicle's radio channels: ``with ls.faults.blackout("2g4", seconds=5): ...``).
    ``time_s`` is the simulated time; ``new_station`` and ``restart_vehicle`` play a ground
    station or a vehicle that restarts."""

    def __init__(self, config: SitlConfig, pipes: Mapping[str, MemoryPipe],
                 station_options: Mapping[str, Any], log: Callable[[str], None] | None) -> None:
        self.config = config
        self._pipes = pipes
        self._station_options = dict(station_options)
        self._log = log
        self.restarts = 0
        self._ports: dict[str, _VehiclePort] = {}
        self.sitl = self._new_sitl()
        self.faults = LinkFaults(self._fault_client())
        self.station = self.new_station()

    #: The address the ground station's datagrams come from, as the vehicle sees it.
    GROUND_ADDRESS = _GROUND

    def inject(self, link: str, data: bytes, sender: tuple[str, int]) -> None:
        """A datagram reaches the vehicle's ``link`` port from ``sender`` (any address; with
        ``GROUND_ADDRESS``, as if from the ground station): a hostile or third-party client,
        as a test plays one. Nothing it is answered reaches it."""
        self._ports[link].others.append((bytes(data), sender))

    @property
    def time_s(self) -> float:
        """Simulated seconds since the start (the event loop's clock)."""
        return asyncio.get_running_loop().time()

    def new_station(self, links: Iterable[str] | None = None, **options: Any) -> GroundStation:
        """Another ground station on this world's links (not started: ``async with`` it), as
        a ground station restarted; close the one before it first. ``links`` default to the
        first station's; ``options`` to its keyword arguments (its ``clock`` and
        ``stamp_us`` to the world's simulated time)."""
        loop = asyncio.get_running_loop()
        kwargs = {**self._station_options, **options}
        names = list(links) if links is not None else kwargs.pop("links")
        kwargs.pop("links", None)
        kwargs = {"clock": StationClock(loop.time, follow_vehicle=False),
                  "stamp_us": lambda: LOCKSTEP_EPOCH_US + round(loop.time() * 1e6), **kwargs}
        return GroundStation({n: f"lockstep:{n}" for n in names},
                             transports={n: self._pipes[n].transport for n in names}, **kwargs)

    def restart_vehicle(self) -> Sitl:
        """The vehicle restarts: a new one, booting at 0 s, with what its state directory kept
        (none unless the configuration names one); what was in flight on the links is lost."""
        self.sitl.close()
        self.restarts += 1
        self.sitl = self._new_sitl()
        self.faults.client = self._fault_client()
        return self.sitl

    def _fault_client(self) -> LocalFaultClient:
        sitl = self.sitl
        return LocalFaultClient(sitl.channels, lambda: sitl.time_s, self.config.sysid)

    def _new_sitl(self) -> Sitl:
        config = self.config
        state = StateDir(config.state_dir, wipe=config.wipe and not self.restarts) \
            if config.state_dir else None
        # A vehicle that restarts boots at 0 s, but its UNIX time (SYSTEM_TIME, its signing
        # timestamps) goes on from where the world's clock is, as a real vehicle's GPS time
        # does: else a signing ground station would take its frames for replays.
        booted_us = round(asyncio.get_running_loop().time() * 1e6) if self.restarts else 0
        self._ports = {n: _VehiclePort(n, p) for n, p in self._pipes.items()}
        return Sitl(config, dict(self._ports), state_dir=state,
                    wall_epoch_us=LOCKSTEP_EPOCH_US + booted_us, log=self._log)

    def _tick(self, loop: asyncio.AbstractEventLoop, max_sim_s: float) -> None:
        """At each 10 ms of simulated time (the loop's ``every``): the vehicle's physics up to
        that instant, then its endpoints there."""
        if loop.time() > max_sim_s + 1e-9:
            raise LockstepTimeoutError(f"lockstep: still running after {max_sim_s:g} s of "
                                       "simulated time")
        sitl = self.sitl
        sitl.advance()


def run(main: Callable[[Lockstep], Awaitable[T]], config: SitlConfig | None = None, *,
        links: Iterable[str] = LINKS, tlog_dir: Path | str | None = None,
        heartbeat_interval_s: float = HEARTBEAT_INTERVAL_S, max_sim_s: float = MAX_SIM_S,
        vehicle_log: Callable[[str], None] | None = None,
        station_options: Mapping[str, Any] | None = None) -> T:
    """Run ``await main(lockstep)`` in a fresh lockstep world and return what it returns.

    ``config``: the vehicle (as ``amphib-sitl`` takes it, default ``SitlConfig()``; its
    ports, speedup and zenoh options do not apply). ``links``: which of 2g4, 40m and wired
    the ground station holds (each vehicle endpoint is there either way). ``tlog_dir``: the
    ground station's tlogs. ``max_sim_s``: ``LockstepTimeoutError`` when ``main`` has not
    returned by then. ``vehicle_log``: the vehicle's log lines (its STATUSTEXTs and the like).
    ``station_options``: more ``GroundStation`` keyword arguments (``link_timeout_s``, ...);
    the station signs with the vehicle's ``config.signing_key`` unless they say otherwise
    (``{"signing_key": None}``: an unsigned station, which a signing vehicle ignores)."""
    names = list(links)
    unknown = [n for n in names if n not in LINKS]
    if unknown or not names:
        raise LockstepError(f"links {', '.join(unknown) or '(none)'}: choose from "
                            f"{', '.join(LINKS)}")
    if not (math.isfinite(max_sim_s) and max_sim_s > 0):
        raise LockstepError(f"max_sim_s {max_sim_s!r}: must be a number > 0")
    config = replace(config or SitlConfig(), speedup=math.inf, zenoh=False)
    options = {"links": names, "tlog_dir": tlog_dir, "signing_key": config.signing_key,
               "heartbeat_interval_s": heartbeat_interval_s, **dict(station_options or {})}

    async def world() -> T:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        ls = Lockstep(config, {name: MemoryPipe(loop) for name in LINKS}, options, vehicle_log)
        try:
            async with ls.station:
                for line in ("lockstep: tlog stamps are simulated time",
                             f"simulated 0 s is {LOCKSTEP_EPOCH}", f"lockstep seed {config.seed}"):
                    ls.station.note(line)
                loop.every(COMMS_DIVIDER / config.rate_hz,
                           functools.partial(ls._tick, loop, max_sim_s))
                try:
                    return await main(ls)
                finally:
                    loop.every(None)
        finally:
            ls.sitl.close()

    return run_virtual(world)


# -- flying a plan --------------------------------------------------------------------------

def config_for_plan(plan: missions.Plan, *, seed: int = 0, sysid: int | None = None,
                    params: Mapping[str, str] | None = None, gps: str = "m8") -> SitlConfig:
    """The vehicle ``plan`` describes, in the plan's world: its home, world, ground antennas
    and declared packs (``params`` override any vehicle parameter). ``LockstepError`` when
    lockstep cannot fly the plan as written."""
    from firmware_sim.sensors.gps import GPS_TYPES
    from firmware_sim.vehicle.params import ParameterError, build_params
    from missions.geometry import build_world
    from missions.sitl_world import plan_antennas

    name = plan.metadata.name
    if len(plan.vehicles) > 1:
        raise LockstepError(f"plan {name!r}: lockstep flies one vehicle, the plan has "
                            f"{len(plan.vehicles)}")
    if plan.start_position is not None and missions.model.resolve(
            plan.home, plan.start_position) != (0.0, 0.0):
        raise LockstepError(f"plan {name!r}: lockstep starts the vehicle at home; the plan's "
                            "start position is elsewhere (move home there)")
    if gps not in GPS_TYPES:
        raise LockstepError(f"--gps {gps!r}: choose from {', '.join(GPS_TYPES)}")
    vehicle = plan.vehicles[0] if plan.vehicles else None
    fitted: dict[str, str] = {}
    if vehicle is not None:  # the packs the plan's budget assumes are the ones fitted
        fitted = {"lipo_capacity_mah": f"{vehicle.aerial_battery_mah:g}",
                  "nimh_capacity_mah": f"{vehicle.aquatic_battery_mah:g}"}
    fitted.update(params or {})
    try:
        build_params(fitted)
    except ParameterError as exc:
        raise LockstepError("; ".join(exc.problems)) from None
    world = build_world(plan)
    return SitlConfig(sysid=sysid if sysid is not None else (vehicle.sysid if vehicle else 1),
                      home=plan.home, water=world.fluid.name, world=world,
                      antennas=plan_antennas(plan), seed=seed, vehicle_params=fitted, gps=gps)


def fly_plan(plan: missions.Plan, *, seed: int = 0, out: Path | str | None = None,
             links: Iterable[str] = LINKS, sysid: int | None = None,
             params: Mapping[str, str] | None = None, gps: str = "m8",
             on_event: EventCallback | None = None, log: Callable[[str], None] | None = None,
             vehicle_log: Callable[[str], None] | None = None,
             heartbeat_interval_s: float = HEARTBEAT_INTERVAL_S,
             timeouts: Timeouts | None = None, max_sim_s: float = MAX_SIM_S) -> FlightSummary:
    """Fly ``plan`` in lockstep with the vehicle it describes (``config_for_plan``): the
    sequencer's summary. Tlogs into ``out`` when given; ``log`` gets the sequencer's progress
    lines, ``vehicle_log`` the vehicle's."""
    config = config_for_plan(plan, seed=seed, sysid=sysid, params=params, gps=gps)
    return fly_config(plan, config, out=out, links=links, on_event=on_event, log=log,
                      vehicle_log=vehicle_log, heartbeat_interval_s=heartbeat_interval_s,
                      timeouts=timeouts, max_sim_s=max_sim_s)


def fly_config(plan: missions.Plan, config: SitlConfig, *, out: Path | str | None = None,
               links: Iterable[str] = LINKS, on_event: EventCallback | None = None,
               log: Callable[[str], None] | None = None,
               vehicle_log: Callable[[str], None] | None = None,
               heartbeat_interval_s: float = HEARTBEAT_INTERVAL_S,
               timeouts: Timeouts | None = None, max_sim_s: float = MAX_SIM_S,
               on_progress: ProgressCallback | None = None) -> FlightSummary:
    """Fly ``plan`` in lockstep against the vehicle ``config`` describes (``on_progress``:
    the uploads', as ``gcs.sequencer.fly`` takes it)."""

    async def main(ls: Lockstep) -> FlightSummary:
        summary = await fly(ls.station, plan, sysid=config.sysid, on_event=on_event,
                            timeouts=timeouts, log=log, on_progress=on_progress)
        summary.clock = {"kind": "lockstep", "epoch": LOCKSTEP_EPOCH, "seed": config.seed}
        return summary

    return run(main, config, links=links, tlog_dir=out, vehicle_log=vehicle_log,
               heartbeat_interval_s=heartbeat_interval_s, max_sim_s=max_sim_s)
