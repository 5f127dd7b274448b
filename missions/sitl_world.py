"""What ``amphib-sitl --world PLAN`` and the lockstep worlds take from a plan: its world, home
and ground antennas.

The firmware does not import this package (docs/design.md, Layers): ``plan_world`` is
registered under the entry-point group ``amphib_sitl.worlds`` (pyproject.toml), where
``firmware_sim.cli`` finds it.
"""

from __future__ import annotations

from dataclasses import replace

import missions
from link_models.budget import GroundAntenna
from missions.geometry import build_world
from missions.model import Plan, resolve
from missions.ready import ready_plans, resolve_plan
from world.fluids import FLUIDS, fluid
from world.geo import Home
from world.world import World

__all__ = ["plan_antennas", "plan_world"]


def plan_antennas(plan: Plan) -> dict[str, tuple[GroundAntenna, ...]]:
    """Each band's ground antennas from a plan (``Plan.effective_antennas()``: none declared
    means one per band at home, 1.5 m up), in plan order, as ``missions.predict`` places
    them: band name -> tuple of ``GroundAntenna`` (NED m from the plan's home). A band the
    plan gives no antenna is left out (the SITL keeps its default one at home)."""
    out: dict[str, tuple[GroundAntenna, ...]] = {}
    for a in plan.effective_antennas():
        n, e = (0.0, 0.0) if a.position is None else resolve(plan.home, a.position)
        out[a.band.value] = (*out.get(a.band.value, ()), GroundAntenna(n, e, a.height_m))
    return out


def plan_world(arg: str, water: str | None
               ) -> tuple[World | None, Home | None, dict[str, tuple[GroundAntenna, ...]],
                          str | None]:
    """(world, home, antennas, None) from a plan's [world], [home] and [[antennas]] (a file,
    or a ready plan by name: ``missions.ready.resolve_plan``), or (None, None, {}, why).
    ``water``: the command line's ``--water``, which replaces the plan's fluid."""
    path = resolve_plan(arg)
    if not path.is_file():
        why = "is a directory" if path.is_dir() else "no such file"
        return None, None, {}, f"{why}, nor a ready plan ({', '.join(ready_plans())})"
    try:
        # read, not checked as a flight: a world is wanted from the file, and a mission over
        # its battery budget still names a place (its planning problems are the GCS's)
        plan = missions.read(path).plan
    except missions.PlanError as exc:
        return None, None, {}, str(exc).splitlines()[0]
    except ValueError as exc:
        return None, None, {}, str(exc)
    world = build_world(plan)
    if water is not None and water in FLUIDS:  # an unknown one is reported with --water
        world = replace(world, fluid=fluid(water))
    return world, plan.home, plan_antennas(plan), None
