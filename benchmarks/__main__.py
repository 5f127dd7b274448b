"""Run every benchmark, print a summary and write benchmarks/results.json (docs/design.md)."""

from __future__ import annotations

import json
import platform
from pathlib import Path

from benchmarks import campaign, fleet, gcs, hostile, link_channel, lockstep, physics, relay, sitl

OUT = Path(__file__).with_name("results.json")


def main() -> None:
    results: dict[str, dict] = {}
    for module in (physics, link_channel, relay, sitl, fleet, lockstep, gcs, hostile,
                   campaign):
        results.update(module.run())
    width = max(len(k) for k in results)
    print(f"benchmarks on {platform.machine()} {platform.python_version()}")
    for name, r in results.items():
        target = "" if r["target"] is None else f"  (target {r['target']:,g})"
        ok = ""
        if r["target"] is not None:
            lower_better = r.get("better") == "lower" or r["unit"] in ("us", "µs", "ms", "MB",
                                                                        "% of a core")
            met = r["value"] <= r["target"] if lower_better else r["value"] >= r["target"]
            ok = "  ok" if met else "  MISSED"
        peer = ""
        if r["peer"] is not None:
            peer = f"  peer {r['peer']:,} ratio {r['value'] / r['peer']:.2f}"
        print(f"  {name:<{width}}  {r['value']:>12,} {r['unit']}{target}{ok}{peer}")
    OUT.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
