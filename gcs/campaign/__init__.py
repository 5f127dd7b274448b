"""Mission-assurance campaigns: many seeded lockstep flights of one plan, and what they say.

Each trial is a deterministic in-process flight (``gcs.lockstep``) whose conditions are drawn
from the campaign seed and the trial index, so trial i is the same flight on any machine and
under any engine. The record of a trial is ``gcs.campaign.record.TrialRecord``.
"""
