"""Mission-assurance campaigns: many seeded lockstep flights of one plan, and what they say.

Each trial is a deterministic in-process flight (``gcs.lockstep``) whose conditions are drawn
from the campaign seed and the trial index, so trial i is the same flight on any machine and
under any engine. The record of a trial is ``gcs.campaign.record.TrialRecord``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["CampaignError", "CampaignUsageError", "TrialRecord", "TrialTask", "VarySpec",
           "draw", "parse_vary", "replay", "run_campaign", "run_trial"]

# Loaded on first use: a worker that needs only the record does not import the runner.
_WHERE = {"CampaignError": "errors", "CampaignUsageError": "errors", "TrialRecord": "record",
          "TrialTask": "trial", "run_trial": "trial", "VarySpec": "conditions",
          "draw": "conditions", "parse_vary": "conditions", "replay": "runner",
          "run_campaign": "runner"}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'gcs.campaign' has no attribute {name!r}")
    import importlib
    return getattr(importlib.import_module(f"gcs.campaign.{_WHERE[name]}"), name)
