"""Several vehicles in one process (``amphib-sitl --fleet N``, docs/sitl.md "Fleets").

Vehicle k (0-based) of a fleet started as instance I with system id S is instance I + k with
system id S + k: its ground ports, claims and zenoh endpoint are those ``amphib-sitl
--instance I+k --sysid S+k`` would have, and its state directory is ``instance-<I+k>`` under
the one given, so a later single run of that instance (``--instance I+k --state-dir
DIR/instance-<I+k>``) takes the vehicle up where the fleet left it. ``run.run_fleet`` paces
them together on one simulated clock.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from firmware_sim.sitl.claims import Claims
from firmware_sim.sitl.vehicle import Sitl, SitlConfig, build_sitl
from protocols.vocabulary import LINKS

MAX_INSTANCE = 99
MAX_SYSID = 254


class FleetError(ValueError):
    """A fleet that cannot be: the message is one line naming what and where."""


def state_subdir(instance: int) -> str:
    """The name of an instance's directory under a fleet's ``--state-dir``."""
    return f"instance-{instance}"


def fleet_configs(config: SitlConfig, n: int, *, subdirs: bool = True) -> list[SitlConfig]:
    """The configuration of each of ``n`` vehicles, ``config`` being vehicle 0's instance and
    sysid (module docstring); ``FleetError`` for a fleet that cannot be. ``subdirs`` False
    keeps ``config.state_dir`` as it is (a single vehicle run as before)."""
    if n < 1:
        raise FleetError(f"--fleet {n}: must be 1 or more")
    last_instance, last_sysid = config.instance + n - 1, config.sysid + n - 1
    if last_instance > MAX_INSTANCE:
        raise FleetError(f"--fleet {n} from --instance {config.instance}: vehicle {n - 1} "
                         f"would be instance {last_instance}; instances are 0-{MAX_INSTANCE}")
    if last_sysid > MAX_SYSID:
        raise FleetError(f"--fleet {n} from sysid {config.sysid}: vehicle {n - 1} would be "
                         f"sysid {last_sysid}; sysids are 1-{MAX_SYSID}")
    if n > 1:
        # One address per link cannot serve several vehicles: each sends from and to its own.
        for option, given in (("--out", config.outs), ("--bind", config.binds)):
            if given:
                raise FleetError(f"{option}: cannot be combined with --fleet {n} (each "
                                 "vehicle's ports come from its instance)")
    out = []
    for k in range(n):
        instance = config.instance + k
        state_dir = config.state_dir
        if state_dir is not None and subdirs:
            state_dir = state_dir / state_subdir(instance)
        out.append(dataclasses.replace(config, instance=instance, sysid=config.sysid + k,
                                       state_dir=state_dir))
    return out


def vehicle_log(log: Callable[[str], None], sysid: int) -> Callable[[str], None]:
    """``log`` with each line saying which vehicle it is about."""
    return lambda line: log(f"sysid {sysid}: {line}")


def build_fleet(config: SitlConfig, n: int, *, wall_epoch_us: int = 0,
                log: Callable[[str], None] | None = None) -> list[Sitl]:
    """``n`` vehicles with their I/O opened (``build_sitl`` each), ``config`` being vehicle
    0's. Every vehicle's claims are taken before any state directory or socket is opened, so a
    busy instance anywhere in the fleet stops it with nothing opened (``ClaimTakenError``);
    any other failure closes the vehicles already built. ``log``: the fleet's log, each
    vehicle's lines prefixed with its sysid (unprefixed for a fleet of one)."""
    configs = fleet_configs(config, n)
    claims: list[Claims] = []
    try:
        for c in configs:
            claims.append(Claims.take(c.sysid, ((link, c.ground_address(link))
                                                for link in LINKS)))
    except BaseException:
        for held in claims:
            held.release()
        raise
    sitls: list[Sitl] = []
    try:
        for k, c in enumerate(configs):
            each = log if log is None or n == 1 else vehicle_log(log, c.sysid)
            sitls.append(build_sitl(c, claims=claims[k], wall_epoch_us=wall_epoch_us,
                                    log=each))
    except BaseException:
        for sitl in sitls:
            sitl.close()
        for held in claims[len(sitls):]:
            held.release()  # build_sitl released the one it failed with; again is harmless
        raise
    return sitls
