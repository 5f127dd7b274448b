"""The paper's applications (section 2) as ready plans, shipped in ``missions/plans/``.

| name (file NAME.toml) | what |
| --- | --- |
| bridge_inspection | deck and pier from the air, the pier's footing under water |
| pipeline_inspection | a half-filled oil pipe, in the liquid and above it |
| blackbox_search | a search pattern at depth at sea, surfacing to report |
| smoke | the shortest plan with every medium change, for tests |

Each one validates; their budget estimates are in their comments and docs/missions.md.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from missions.files import load
from missions.model import Plan

__all__ = ["PLANS_DIR", "load_ready", "ready_plans", "resolve_plan"]

#: The directory of the shipped plans (package data).
PLANS_DIR = Path(str(resources.files("missions") / "plans"))


def ready_plans() -> dict[str, Path]:
    """Name -> path of every shipped plan, sorted by name."""
    return {p.stem: p for p in sorted(PLANS_DIR.glob("*.toml"))}


def load_ready(name: str) -> Plan:
    """The shipped plan ``name`` (e.g. "bridge_inspection"), loaded and checked."""
    plans = ready_plans()
    if name not in plans:
        raise KeyError(f"no ready plan {name!r} (there are: {', '.join(plans)})")
    return load(plans[name])


def resolve_plan(arg: str | Path) -> Path:
    """The plan file a command line's PLAN argument names: a path that exists, else a ready
    plan by name ("smoke", "bridge_inspection", with or without ".toml"), else ``arg`` as a
    path, so that the loader reports it missing (its message lists the ready plans)."""
    path = Path(arg)
    if path.exists():
        return path
    text = str(arg)
    name = text[:-5] if text.endswith(".toml") else text
    if "/" not in name and "\\" not in name:
        plans = ready_plans()
        if name in plans:
            return plans[name]
    return path
