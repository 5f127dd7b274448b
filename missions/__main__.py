"""``python -m missions``: validate a plan, or convert it between formats (docs/missions.md).

    python -m missions validate FILE
    python -m missions convert IN OUT [--phase I] [--medium aerial|aquatic] [--local]
    python -m missions plans

The format is chosen by the extension: .toml (the amphibious plan), .waypoints (QGC WPL 110)
or .plan (QGroundControl). A problem with the user's input is one line per problem on stderr
and exit status 2, never a traceback; a valid plan prints a short summary (and its warnings
on stderr) and exits 0.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from missions.check import Report
from missions.errors import PlanError
from missions.estimate import PackUse
from missions.fence import summary_lines
from missions.files import convert, validate
from missions.model import Medium
from missions.ready import ready_plans


def _pack(use: PackUse, reserve_pct: float) -> str:
    time = f"{use.time_s:.1f} s" if use.time_s < 120 else f"{use.time_s / 60:.1f} min"
    # the budget is the plan's reserve's or, when that leaves more, the low failsafe's
    limit = (f"the low failsafe's {use.failsafe_mah:g} mAh kept" if use.failsafe_binds(
        reserve_pct) else f"a {reserve_pct:g} % reserve")
    return (f"{time} ≈ {use.used_mah:.0f} of {use.usable_mah:.0f} mAh usable "
            f"({use.capacity_mah:g} mAh pack; budget {use.budget_mah(reserve_pct):.0f} mAh with "
            f"{limit})")


def summary(report: Report, source: str) -> list[str]:
    """The lines ``validate`` prints for a valid plan."""
    plan = report.plan
    media = ", ".join(p.medium.value for p in plan.phases)
    count = sum(len(p.items) for p in plan.phases)
    lines = [f"{source}: valid: {plan.metadata.name!r}, {len(plan.phases)} phase"
             f"{'s' if len(plan.phases) != 1 else ''} ({media}), {count} items"]
    reserve = plan.constraints.reserve_pct or 0.0
    assert report.estimate is not None  # a valid plan always has one
    for vehicle, (aerial, aquatic) in report.estimate.totals().items():
        lines.append(f"  {vehicle}: in the air {_pack(aerial, reserve)}")
        lines.append(f"  {vehicle}: in the water {_pack(aquatic, reserve)}")
    lines += [f"  {line}" for line in summary_lines(plan, report.estimate)]
    return lines


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m missions",
        description="Validate amphibious mission plans and convert them between .toml, "
                    ".waypoints (QGC WPL 110) and .plan (QGroundControl).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    medium = {"choices": [m.value for m in Medium], "default": None,
              "help": "the phase's medium, for a mission file whose medium cannot be inferred"}
    v = sub.add_parser("validate", help="check a plan; print its estimate or its problems")
    v.add_argument("file", metavar="FILE")
    v.add_argument("--medium", **medium)
    c = sub.add_parser("convert", help="convert IN to OUT (formats by extension)")
    c.add_argument("source", metavar="IN")
    c.add_argument("target", metavar="OUT")
    c.add_argument("--phase", type=int, default=None, metavar="I",
                   help="write only phase I (to a .waypoints or .plan file)")
    c.add_argument("--medium", **medium)
    c.add_argument("--local", action="store_true",
                   help="from a mission file: write positions as north/east metres from home")
    sub.add_parser("plans", help="list the ready plans shipped with the package")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "validate":
            medium = Medium(args.medium) if args.medium else None
            report = validate(args.file, medium=medium)
            for warning in report.warnings:
                print(warning.located(args.file, warning.line), file=sys.stderr)
            print("\n".join(summary(report, args.file)))
        elif args.command == "convert":
            medium = Medium(args.medium) if args.medium else None
            written = convert(args.source, args.target, phase=args.phase, medium=medium,
                              local=args.local)
            for path in written:
                print(f"wrote {path}")
        else:
            for name, path in ready_plans().items():
                print(f"{name}\t{path}")
    except PlanError as exc:
        for issue in exc.issues:
            print(issue, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
