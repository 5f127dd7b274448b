"""One trial: fly the plan once in lockstep under the conditions drawn for its index."""

from __future__ import annotations

from dataclasses import dataclass

from gcs.campaign.record import TrialRecord

__all__ = ["TrialTask", "infrastructure_record", "run_trial"]


@dataclass(frozen=True)
class TrialTask:
    """What a worker needs to fly trial ``trial`` (picklable, small): the plan's file, the
    campaign seed, the vary spec (``gcs.campaign.conditions.VarySpec``), and where to write
    the trial's tlogs (a directory, or None for none)."""

    plan_path: str
    campaign_seed: int
    trial: int
    vary: object  # VarySpec
    tlog_dir: str | None = None
    attempt: int = 1


def infrastructure_record(task: TrialTask, reason: str, wall_s: float = 0.0) -> TrialRecord:
    raise NotImplementedError


def run_trial(task: TrialTask) -> TrialRecord:
    raise NotImplementedError
