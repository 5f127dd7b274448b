"""The engine contract: what runs a campaign's trials (``local``: a process pool on this
machine, ``gcs.campaign.local``; ``ray``: a Ray cluster, ``gcs.campaign.ray_engine``).

An engine's ``run(tasks, on_record)`` runs ``gcs.campaign.trial.run_trial`` for every task
and calls ``on_record`` once per task as each finishes, in any order, from the thread that
called ``run``. A task whose worker dies (the process killed, ``os._exit``) is retried once
on a fresh worker (its record then says ``attempt=2``); when that one dies too, the engine
gives the task an ``outcome="infrastructure"`` record (``gcs.campaign.trial.infrastructure_record``)
whose reason says what happened. An exception inside ``run_trial`` never reaches the engine:
``run_trial`` turns it into an infrastructure record itself.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol, runtime_checkable

from gcs.campaign.record import TrialRecord
from gcs.campaign.trial import TrialTask

__all__ = ["Engine", "RecordCallback"]

RecordCallback = Callable[[TrialRecord], None]


@runtime_checkable
class Engine(Protocol):
    def run(self, tasks: Sequence[TrialTask], on_record: RecordCallback) -> None:
        """Run every task; ``on_record`` once per task as each finishes (any order)."""
        ...
