"""``make demo``: a SITL and the bridge-inspection plan, flown end to end over the radios.

The ground station holds only the two radio links (2g4 and 40m), so everything it sees has
passed through the link models: the 2.4 GHz link goes dark when the vehicle dives and the
40 MHz link carries it under water. Tlogs, the plot and summary.json land in ``--out``.
The SITL is fitted with the packs the plan's budget assumes (the bridge plan's 600 mAh LiPo,
``--param lipo_capacity_mah=600``), as a user fits them: the default 400 mAh pack is too small
for it, and the ground station's pre-flight refuses a vehicle whose packs are not the plan's.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import missions
from gcs.errors import GcsError
from gcs.sequencer import FlightSummary, fly
from gcs.station import GroundStation
from missions.ready import resolve_plan


def main(argv: Sequence[str] | None = None) -> int:
    from firmware_sim.testing import SitlProcess

    p = argparse.ArgumentParser(prog="python -m gcs.demo", description=__doc__)
    p.add_argument("--plan", default="bridge_inspection", help="a ready plan's name or a file")
    p.add_argument("--speedup", type=float, default=10.0,
                   help="the SITL's speedup (default 10); the ground station follows its clock")
    p.add_argument("--out", type=Path, default=Path("demo-out"))
    args = p.parse_args(argv)
    plan = missions.load(resolve_plan(args.plan))
    packs: tuple[str, ...] = ()
    if plan.vehicles:
        v = plan.vehicles[0]
        packs = ("--param", f"lipo_capacity_mah={v.aerial_battery_mah:g}",
                 "--param", f"nimh_capacity_mah={v.aquatic_battery_mah:g}")
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    print(f"starting a SITL at {args.speedup:g}x and flying {plan.metadata.name!r} over the "
          f"2g4 and 40m radios", flush=True)
    with tempfile.TemporaryDirectory() as state, \
            SitlProcess(Path(state), speedup=args.speedup, extra_args=packs) as sitl:
        links = {n: f"udpin:127.0.0.1:{sitl.ground_port(n)}" for n in ("2g4", "40m")}

        async def run() -> FlightSummary:
            async with GroundStation(links, tlog_dir=args.out) as gs:
                return await fly(gs, plan, log=lambda line: print(line, flush=True))

        try:
            summary = asyncio.run(run())
        except GcsError as exc:
            print(f"demo: {exc}", file=sys.stderr)
            return 1
    (args.out / "summary.json").write_text(json.dumps(summary.as_dict(), indent=2) + "\n")
    try:
        from gcs.plot import plot_flight
        plot_flight(sorted(args.out.glob("*.tlog")), args.out / "flight.png")
        print(f"wrote {args.out}/flight.png")
    except ImportError:
        print("no plot: the plot extra (matplotlib) is not installed")
    print("\n".join(summary.lines()))
    print(f"tlogs, plot and summary.json in {args.out}/ ({time.monotonic() - t0:.0f} s wall)")
    return 0 if summary.ok else 1


if __name__ == "__main__":
    sys.exit(main())
