"""Fly a mission plan from a script: connect, load, check, fly with progress, summary.

    python examples/fly_plan.py missions/plans/smoke.toml            # SITL instance 0's radios
    python examples/fly_plan.py PLAN 2g4=udpin:127.0.0.1:14550 ...   # or explicit links
"""

import asyncio
import sys

import missions
from gcs import GroundStation, fly, instance_links


async def main(plan_path: str, links: dict[str, str]) -> int:
    plan = missions.load(plan_path)  # a valid plan, or one PlanError listing every problem
    report = missions.check(plan)  # time and battery per phase, warnings
    print(f"{plan.metadata.name}: {len(plan.phases)} phases, {len(report.warnings)} warnings")
    async with GroundStation(links) as gs:
        summary = await fly(gs, plan, on_event=lambda event: print(event.line()))
    print("\n".join(summary.lines()))
    return 0 if summary.ok else 1


if __name__ == "__main__":
    given = dict(arg.split("=", 1) for arg in sys.argv[2:])
    sys.exit(asyncio.run(main(sys.argv[1], given or instance_links(0, ("2g4", "40m")))))
