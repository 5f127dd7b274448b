"""``python -m missions``: validate a plan, or convert it between formats (docs/missions.md).

    python -m missions validate PLAN [--medium M] [--aerial-mah MAH] [--aquatic-mah MAH]
                                     [--vehicle FILE]
    python -m missions convert IN OUT [--phase I] [--medium M] [--local] [pack options]
    python -m missions plans

PLAN is a file or a ready plan's name (``validate smoke``). A file's format is its content's
(docs/missions.md): a TOML plan, QGC WPL 110 (.waypoints, .txt, .mission) or a
QGroundControl .plan; OUT's format is its extension's.

``validate`` is the planning check: every problem, one line each on stderr, and exit status
2 if any is an error; a valid plan prints a short summary (and its warnings on stderr).
``convert`` changes the format: it writes OUT whenever IN can be read and translated, prints
the planning problems as warnings on stderr and exits 0; only a file that cannot be read,
translated or written stops it (exit 2, or 1 if writing failed). Exit statuses and -v/-q as
every command line of the project (protocols.console), never a traceback.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from missions.check import Report
from missions.errors import Issue, PlanError, Severity
from missions.estimate import PackUse
from missions.fence import summary_lines
from missions.files import WriteError, convert_file, read
from missions.model import Domain
from missions.ready import ready_plans, resolve_plan
from missions.vehicles import add_vehicle_options, vehicle_options
from protocols.console import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_USAGE,
    add_standard_options,
    configure_logging,
)

log = logging.getLogger("missions")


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
        description="Validate amphibious mission plans, and convert them between .toml, "
                    "QGC WPL 110 (.waypoints, .txt, .mission) and .plan (QGroundControl).",
        epilog="exit status: 0 done, 1 a file could not be written, 2 a usage mistake or "
               "invalid input (validate: a plan with a planning error)")
    add_standard_options(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add_medium(p: argparse.ArgumentParser) -> None:
        p.add_argument("--medium", choices=[m.value for m in Domain], default=None,
                       help="the phase's medium, for a mission file whose medium cannot be "
                            "inferred")

    v = sub.add_parser("validate", help="check a plan: its estimate, or its problems (exit 2)")
    v.add_argument("file", metavar="PLAN", help="a plan or mission file, or a ready plan's "
                                                "name (python -m missions plans)")
    add_medium(v)
    add_vehicle_options(v)
    c = sub.add_parser("convert", help="convert IN to OUT (OUT's format by its extension); "
                                       "planning problems are warnings")
    c.add_argument("source", metavar="IN", help="a file, or a ready plan's name")
    c.add_argument("target", metavar="OUT")
    c.add_argument("--phase", type=int, default=None, metavar="I",
                   help="write only phase I (to a mission file)")
    add_medium(c)
    c.add_argument("--local", action="store_true",
                   help="from a mission file: write positions as north/east metres from home")
    add_vehicle_options(c)
    sub.add_parser("plans", help="list the ready plans shipped with the package")
    return parser


def _say(issues: Sequence[Issue], *, as_warnings: bool = False) -> None:
    """One line per issue on stderr; errors as warnings if ``as_warnings`` (convert)."""
    for issue in issues:
        if as_warnings and issue.is_error:
            issue = Issue(issue.message, issue.path, issue.key, issue.line, issue.source,
                          Severity.WARNING)
        print(issue, file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    configure_logging(args)
    quiet = args.quiet
    try:
        if args.command == "plans":
            for name, path in ready_plans().items():
                print(f"{name}\t{path}")
            return EXIT_OK
        vehicle = vehicle_options(args)
        medium = Domain(args.medium) if args.medium else None
        if args.command == "validate":
            path = resolve_plan(args.file)
            report = read(path, medium=medium, vehicle=vehicle)
            if not report.ok:
                # every problem, errors first; the warnings too, since they explain errors
                _say(PlanError(report.issues).issues)
                return EXIT_USAGE
            if quiet < 1:
                _say(report.warnings)
            if quiet < 2:
                print("\n".join(summary(report, str(path))))
            return EXIT_OK
        source = resolve_plan(args.source)
        done = convert_file(source, args.target, phase=args.phase, medium=medium,
                            local=args.local, vehicle=vehicle)
        if quiet < 1:
            _say(PlanError.ordered(done.issues), as_warnings=True)
        log.info("%s: %d planning error(s), %d warning(s)", source, len(done.report.errors),
                 len(done.report.warnings))
        if quiet < 2:
            for written in done.written:
                print(f"wrote {written}")
        return EXIT_OK
    except WriteError as exc:
        _say(exc.issues)
        return EXIT_FAILED
    except PlanError as exc:
        _say(exc.issues)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
