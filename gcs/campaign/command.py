"""``amphib-gcs campaign``: the command line of a campaign (``gcs.cli`` adds the parser and
dispatches here).

    amphib-gcs campaign PLAN --trials N [--seed S] [--vary KEY=SPEC]... [--engine local|ray]
                         [--address ADDR] [--workers K] [--tlogs] --out DIR [--resume]
    amphib-gcs campaign --replay DIR --trial I [--out TLOGDIR]

Exit 0 when the campaign ran (whatever its success rate), 2 for a usage mistake (one line),
1 when the campaign itself could not run (its directory, its engine).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, TypeVar

from gcs.campaign.errors import CampaignError, CampaignUsageError
from gcs.campaign.record import TrialRecord
from protocols.console import EXIT_FAILED, EXIT_OK, EXIT_USAGE, progress

_P = TypeVar("_P", bound=argparse.ArgumentParser)

__all__ = ["VARY_HELP", "add_campaign_parser", "campaign_main"]

VARY_HELP = """\
--vary KEY=LO:HI (uniform), KEY=VALUE (fixed) or fluid=a,b (choices); repeatable, once a key:
  current_speed_m_s  water current, m/s (>= 0)          current_dir_deg  towards, deg from north
  fluid              fresh, brackish, sea (plans in water only)
  aerial_pack        fitted pack / the plan's label (> 0; BATT_CAPACITY stays the label)
  aquatic_pack       the same for the aquatic pack       mass  factor on the vehicle's mass
  faults_per_min     radio faults a minute of the plan's estimated time (blackouts and
                     degradations on 2g4 and 40m); fault_s: their length (default 1:10);
                     fault_loss_db: a degradation's extra loss (default 6:30)
Not varied: the plan's own values, no faults; every trial draws its SITL seed.
Example: --vary current_speed_m_s=0:0.4 --vary current_dir_deg=0:360 --vary fluid=fresh,sea
         --vary aerial_pack=0.9:1.0 --vary mass=0.97:1.03 --vary faults_per_min=0:1"""


def add_campaign_parser(sub: argparse._SubParsersAction[_P]) -> _P:
    c = sub.add_parser(
        "campaign", help="fly a plan many times under drawn conditions; a summary and report",
        description="Fly PLAN --trials times in lockstep, each trial's conditions drawn from "
        "the seed and its index; records to DIR/records.jsonl as each ends, a summary table "
        "and DIR/report.html at the end.", epilog=VARY_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("plan", nargs="?", help="a plan file, or a ready plan's name")
    c.add_argument("--trials", type=int, help="how many trials")
    c.add_argument("--seed", type=int, default=0, help="the campaign seed (default 0)")
    c.add_argument("--vary", action="append", default=[], metavar="KEY=SPEC",
                   help="a condition to vary (below); repeatable")
    c.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="local: worker processes here (default); ray: a Ray cluster")
    c.add_argument("--address", help="the Ray cluster's address (auto, or HOST:PORT)")
    c.add_argument("--workers", type=int, help="worker processes (default: every core)")
    c.add_argument("--out", type=Path, help="the campaign's directory (with --replay: where "
                   "the replayed tlogs go)")
    c.add_argument("--resume", action="store_true",
                   help="go on with the campaign in --out: the trials not yet recorded")
    c.add_argument("--tlogs", action="store_true",
                   help="keep every trial's tlogs in DIR/tlogs/trial-NNNNN/")
    c.add_argument("--replay", type=Path, metavar="DIR",
                   help="fly one trial of the campaign in DIR again (with --trial)")
    c.add_argument("--trial", type=int, help="the trial --replay flies")
    return c


def campaign_main(args: argparse.Namespace) -> int:
    try:
        if args.replay is not None:
            return _replay(args)
        return _campaign(args)
    except CampaignUsageError as exc:
        print(f"amphib-gcs campaign: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (CampaignError, OSError) as exc:  # OSError: its own directory or processes
        print(f"amphib-gcs campaign: {exc}", file=sys.stderr)
        return EXIT_FAILED


def _replay(args: argparse.Namespace) -> int:
    from gcs.campaign.runner import replay
    for option in ("plan", "trials", "resume", "tlogs", "address", "workers"):
        if getattr(args, option) not in (None, False):
            raise CampaignUsageError(f"--replay takes --trial and --out only, not --{option}")
    if args.trial is None:
        raise CampaignUsageError("--replay DIR needs --trial I")
    record = replay(args.replay, args.trial, args.out)
    where = args.out or args.replay / "replay" / f"trial-{args.trial:05d}"
    print(f"trial {record.trial}: {_outcome(record)}; tlogs in {where}")
    return EXIT_OK


def _campaign(args: argparse.Namespace) -> int:
    from gcs.campaign.runner import run_campaign
    if args.plan is None:
        raise CampaignUsageError("give a PLAN (or --replay DIR --trial I)")
    if args.trials is None:
        raise CampaignUsageError("--trials N is required")
    if args.out is None:
        raise CampaignUsageError("--out DIR is required")
    if args.trial is not None:
        raise CampaignUsageError("--trial applies to --replay")
    counts = {"ok": 0, "failed": 0, "infra": 0}
    bar: Any = None

    def start(total: int, already: int) -> None:
        nonlocal bar
        bar = progress(total, "campaign", "trial")
        bar.set_to(already)

    def record(r: TrialRecord) -> None:
        counts["ok" if r.ok else "infra" if r.outcome == "infrastructure" else "failed"] += 1
        if bar is not None:
            bar.set_postfix(completed=counts["ok"], failed=counts["failed"],
                            infra=counts["infra"])
            bar.update(1)

    try:
        result = run_campaign(args.plan, trials=args.trials, out=args.out, seed=args.seed,
                              vary=args.vary, engine=args.engine, workers=args.workers,
                              address=args.address, resume=args.resume, tlogs=args.tlogs,
                              on_record=record, on_start=start)
    finally:
        if bar is not None:
            bar.close()
    for line in summary_lines(result.records, Path(result.meta.plan_path), result.directory):
        print(line)
    return EXIT_OK


def summary_lines(records: list[TrialRecord], plan_path: Path, directory: Path) -> list[str]:
    """The summary table (``gcs.campaign.summary``, against ``missions.predict``'s nominal)
    and the report written beside the records (``gcs.campaign.report``, ``report.html``); a
    ``summary.json`` beside them."""
    import missions
    from gcs.campaign.report import PLOTS_MISSING, plots_available, write_report
    from gcs.campaign.summary import nominal_from_plan, summarize

    summary = summarize(records, nominal_from_plan(missions.load(plan_path)))
    lines = list(summary.lines())
    (directory / "summary.json").write_text(json.dumps(summary.as_dict(), indent=2) + "\n")
    report = write_report(summary, records, directory / "report.html")
    note = "" if plots_available() else f" ({PLOTS_MISSING})"
    return [*lines, f"report: {report}{note}"]


def _outcome(r: TrialRecord) -> str:
    if r.ok:
        return f"success in {r.sim_s} s simulated"
    where = f" in phase {r.failed_phase} {r.failed_phase_name}" if r.failed_phase_name else ""
    return f"{r.outcome}{where}: {r.reason}"
