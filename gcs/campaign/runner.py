"""Running a campaign: the plan checked, the directory prepared (or resumed), the tasks of
the trials not yet recorded handed to an engine, each record stored as it arrives; and the
replay of one trial.

    result = run_campaign("smoke", trials=8, seed=1, vary=["aerial_pack=0.9:1.0"], out="c1")
    result.records  # every trial's record, in trial order

Tlogs: ``tlogs=True`` keeps every trial's in ``DIR/tlogs/trial-NNNNN/``; ``replay(DIR, i,
out)`` flies trial i again into ``out``: the same bytes (lockstep is deterministic and the
task is the same).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.campaign.conditions import VarySpec, check_plan, parse_vary
from gcs.campaign.engine import Engine
from gcs.campaign.errors import CampaignError, CampaignUsageError
from gcs.campaign.record import TrialRecord
from gcs.campaign.store import (
    CampaignMeta,
    RecordWriter,
    plan_sha256,
    read_meta,
    read_records,
    write_meta,
)
from gcs.campaign.trial import TrialTask, run_trial

__all__ = ["CampaignResult", "make_engine", "replay", "run_campaign", "tlog_dir"]

MAX_TRIALS = 1_000_000


@dataclass
class CampaignResult:
    directory: Path
    meta: CampaignMeta
    records: list[TrialRecord]  # in trial order
    ran: int  # how many trials this call flew (the others were on disk already)

    @property
    def completed(self) -> int:
        return sum(1 for r in self.records if r.outcome == "success")

    @property
    def infrastructure(self) -> int:
        return sum(1 for r in self.records if r.outcome == "infrastructure")


def tlog_dir(directory: Path, trial: int) -> Path:
    return directory / "tlogs" / f"trial-{trial:05d}"


def load_plan(plan: str | Path) -> tuple[Path, Any]:
    """The plan file and plan ``plan`` names (a path or a ready plan's name);
    ``CampaignUsageError`` when it is missing, invalid or not flyable in lockstep."""
    import missions
    from gcs import lockstep
    path = missions.resolve_plan(plan)
    if not path.exists():
        raise CampaignUsageError(f"{plan}: no such file, and no ready plan of that name "
                                 f"(ready: {', '.join(sorted(missions.ready_plans()))})")
    try:
        loaded = missions.load(path)
        lockstep.config_for_plan(loaded)
    except missions.PlanError as exc:
        issues = getattr(exc, "issues", None) or [exc]
        raise CampaignUsageError(f"{path}: " + "; ".join(str(i) for i in issues)) from None
    except lockstep.LockstepError as exc:
        raise CampaignUsageError(f"{path}: {exc}") from None
    except (ValueError, OSError) as exc:
        raise CampaignUsageError(f"{path}: {exc}") from None
    return path.resolve(), loaded


def make_engine(engine: str | Engine = "local", *, workers: int | None = None,
                address: str | None = None) -> Engine:
    if not isinstance(engine, str):
        return engine
    if engine == "local":
        if address is not None:
            raise CampaignUsageError("--address applies to --engine ray")
        from gcs.campaign.local import LocalEngine
        return LocalEngine(workers=workers)
    if engine == "ray":
        try:
            from gcs.campaign.ray_engine import RayEngine
        except ImportError as exc:
            raise CampaignUsageError(f"--engine ray needs Ray (pip install -e '.[cluster]'): "
                                     f"{exc}") from None
        return RayEngine(address=address, workers=workers)
    raise CampaignUsageError(f"--engine {engine!r}: choose local or ray")


def run_campaign(plan: str | Path, *, trials: int, out: str | Path, seed: int = 0,
                 vary: Sequence[str] | VarySpec = (), engine: str | Engine = "local",
                 workers: int | None = None, address: str | None = None,
                 resume: bool = False, tlogs: bool = False,
                 on_record: Callable[[TrialRecord], None] | None = None,
                 on_start: Callable[[int, int], None] | None = None) -> CampaignResult:
    """Fly ``trials`` trials of ``plan`` into ``out`` (see the module docstring).
    ``on_start(total, already)`` once the tasks are known; ``on_record`` per new record.
    ``CampaignUsageError`` for what was asked wrong (nothing written then)."""
    if not isinstance(trials, int) or not 1 <= trials <= MAX_TRIALS:
        raise CampaignUsageError(f"--trials {trials}: must be 1 to {MAX_TRIALS}")
    if not isinstance(seed, int) or seed < 0:
        raise CampaignUsageError(f"--seed {seed}: must be an integer >= 0")
    spec = vary if isinstance(vary, VarySpec) else parse_vary(vary)
    path, loaded = load_plan(plan)
    world = loaded.world
    check_plan(spec, loaded.metadata.name,
               world.preset != "dry_land" or world.water_polygon is not None, world.fluid)
    directory = Path(out)
    meta = CampaignMeta(str(path), plan_sha256(path), loaded.metadata.name, seed, trials,
                        tuple(spec.as_texts()))
    if directory.exists() and not directory.is_dir():
        raise CampaignUsageError(f"--out {directory}: not a directory")
    done: dict[int, TrialRecord] = {}
    if resume:
        old = read_meta(directory)
        changes = old.differences(meta)
        if changes:
            raise CampaignUsageError(f"--resume {directory}: not the same campaign: "
                                     f"{'; '.join(changes)}")
        for r in read_records(directory):
            done.setdefault(r.trial, r)
    elif directory.exists() and any(directory.iterdir()):
        raise CampaignUsageError(f"--out {directory}: not empty (give --resume to go on with "
                                 "the campaign there, or another directory)")
    engine_ = make_engine(engine, workers=workers, address=address)
    try:
        write_meta(directory, meta)
    except OSError as exc:
        raise CampaignError(f"--out {directory}: {exc}") from None
    tasks = [TrialTask(str(path), seed, i, spec,
                       str(tlog_dir(directory, i)) if tlogs else None)
             for i in range(trials) if i not in done]
    if on_start is not None:
        on_start(trials, len(done))
    ran = 0
    with RecordWriter(directory) as writer:
        def store(record: TrialRecord) -> None:
            nonlocal ran
            if record.trial in done:  # an engine that answers twice: keep the first
                return
            done[record.trial] = record
            writer.write(record)
            ran += 1
            if on_record is not None:
                on_record(record)
        engine_.run(tasks, store)
    missing = [t.trial for t in tasks if t.trial not in done]
    if missing:
        raise CampaignError(f"the engine gave no record for {len(missing)} trial(s) "
                            f"(first: {missing[0]})")
    return CampaignResult(directory, meta, [done[i] for i in range(trials)], ran)


def _campaign_plan(meta: CampaignMeta) -> Path:
    """The plan file with the campaign's bytes: where the campaign read it, or, when that file
    is gone or changed (a checkout moved or deleted), the ready plan with the same SHA-256."""
    path = Path(meta.plan_path)
    if path.exists() and plan_sha256(path) == meta.plan_sha256:
        return path
    from missions.ready import ready_plans

    for ready in ready_plans().values():
        if plan_sha256(ready) == meta.plan_sha256:
            return ready
    raise CampaignUsageError(f"{path}: the plan is gone or changed since the campaign (its "
                             "sha256 differs) and no ready plan has its bytes")


def replay(directory: str | Path, trial: int, out: str | Path | None = None) -> TrialRecord:
    """Fly trial ``trial`` of the campaign in ``directory`` again, its tlogs into ``out``
    (default ``DIR/replay/trial-NNNNN``); its record (not stored). The plan is the file the
    campaign read, or the ready plan with its bytes (``_campaign_plan``)."""
    directory = Path(directory)
    meta = read_meta(directory)
    if not 0 <= trial < meta.trials:
        raise CampaignUsageError(f"--trial {trial}: the campaign has trials 0 to "
                                 f"{meta.trials - 1}")
    path = _campaign_plan(meta)
    target = Path(out) if out is not None else directory / "replay" / f"trial-{trial:05d}"
    if target.exists() and any(target.iterdir()):
        raise CampaignUsageError(f"--out {target}: not empty")
    target.mkdir(parents=True, exist_ok=True)
    return run_trial(TrialTask(str(path), meta.seed, trial, parse_vary(meta.vary), str(target)))
