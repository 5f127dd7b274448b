"""One trial's record: its conditions, what happened, and the figures a summary is made of.

A record is written as one JSON object a line (``records.jsonl`` in the campaign's directory)
as soon as its trial ends, so a killed campaign loses nothing. Everything in a record but
``wall_s`` and ``attempt`` is a function of (plan, campaign seed, trial index): the same on
any machine and engine, bit for bit (``deterministic_part``).

Units: seconds of simulated time unless the name says wall; mAh; dB.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

__all__ = ["OUTCOMES", "Outcome", "TrialRecord", "json_ready"]

Outcome = Literal["success", "failure", "infrastructure"]
#: success: every phase of the plan succeeded; failure: the mission failed (the vehicle, its
#: packs, its links: ``reason`` and ``failed_phase`` say how); infrastructure: the trial could
#: not be run (its worker died twice, an exception in our code), which is not a mission result.
OUTCOMES: tuple[Outcome, ...] = ("success", "failure", "infrastructure")

SCHEMA = 1


@dataclass(frozen=True)
class TrialRecord:
    plan: str  # the plan's name
    campaign_seed: int
    trial: int  # the index, 0-based
    # The drawn conditions: flat, JSON-ready values ("sitl_seed": 123, "current_speed_m_s":
    # 0.21, "fluid": "sea", "aerial_pack_factor": 0.93, ...) and the radio faults drawn, each
    # {"band", "kind", "start_s", "duration_s", ...the fault's magnitudes}.
    conditions: dict[str, Any]
    faults: list[dict[str, Any]]
    outcome: Outcome
    reason: str | None = None  # why it failed (the sequencer's reason), or the infra error
    failed_phase: int | None = None
    failed_phase_name: str | None = None
    sim_s: float | None = None  # the whole flight, simulated seconds
    phase_sim_s: list[float | None] = field(default_factory=list)  # per phase of the plan
    # per band: the dark periods the ground station saw, count and total simulated seconds
    dark_periods: dict[str, int] = field(default_factory=dict)
    dark_s: dict[str, float] = field(default_factory=dict)
    # per pack ("aerial", "aquatic"): mAh used, and the margin left to the pack's capacity
    energy_used_mah: dict[str, float] = field(default_factory=dict)
    energy_margin_mah: dict[str, float] = field(default_factory=dict)
    # per band: the lowest link margin (dB above the receiver's sensitivity) during the flight
    min_link_margin_db: dict[str, float | None] = field(default_factory=dict)
    wall_s: float = 0.0  # wall seconds the trial took (not deterministic)
    attempt: int = 1  # 2 when its first worker died (not deterministic)
    schema: int = SCHEMA

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_json(self) -> str:
        """One line of JSON (no NaN or infinity: they become null)."""
        return json.dumps(json_ready(self.as_dict()), sort_keys=True, separators=(",", ":"))

    @classmethod
    def from_json(cls, line: str) -> TrialRecord:
        data = json.loads(line)
        if not isinstance(data, dict) or data.get("schema") != SCHEMA:
            raise ValueError(f"not a trial record of schema {SCHEMA}")
        known = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in known})

    def deterministic_part(self) -> dict[str, Any]:
        """The record without what depends on the machine (``wall_s``, ``attempt``)."""
        d: dict[str, Any] = json_ready(self.as_dict())  # a dict stays a dict
        del d["wall_s"], d["attempt"]
        return d

    @property
    def ok(self) -> bool:
        return self.outcome == "success"


def json_ready(value: Any) -> Any:
    """``value`` with every NaN or infinity (which JSON has not) made None, through dicts and
    lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    return value
