"""A campaign's directory: ``campaign.json`` (what was asked) and ``records.jsonl`` (one
``TrialRecord`` a line, appended, flushed and fsynced as each trial ends).

JSON Lines is enough here: a record is a few hundred bytes, written once, read whole by the
summary; a kill can cut only the last line, which ``read_records`` drops (and ``--resume``
re-runs that trial). ``--resume`` refuses a directory whose plan (its bytes' SHA-256), seed,
trial count or vary spec differ from what is asked now.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from gcs.campaign.errors import CampaignError, CampaignUsageError
from gcs.campaign.record import TrialRecord

__all__ = ["CAMPAIGN_FILE", "RECORDS_FILE", "CampaignMeta", "RecordWriter", "plan_sha256",
           "read_meta", "read_records", "write_meta"]

CAMPAIGN_FILE = "campaign.json"
RECORDS_FILE = "records.jsonl"
META_SCHEMA = 1


def plan_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass(frozen=True)
class CampaignMeta:
    plan_path: str
    plan_sha256: str
    plan: str  # its name
    seed: int
    trials: int
    vary: tuple[str, ...]  # VarySpec.as_texts()
    schema: int = META_SCHEMA

    def as_dict(self) -> dict[str, Any]:
        return {"plan_path": self.plan_path, "plan_sha256": self.plan_sha256,
                "plan": self.plan, "seed": self.seed, "trials": self.trials,
                "vary": list(self.vary), "schema": self.schema}

    def differences(self, other: CampaignMeta) -> list[str]:
        """What ``other`` (asked now) changes from this (on disk): empty when resumable."""
        out = []
        if self.plan_sha256 != other.plan_sha256:
            out.append(f"the plan (was {self.plan_path}, sha256 {self.plan_sha256[:12]})")
        if self.seed != other.seed:
            out.append(f"the seed (was {self.seed})")
        if self.trials != other.trials:
            out.append(f"the trial count (was {self.trials})")
        if tuple(self.vary) != tuple(other.vary):
            out.append("the vary spec (was " + (" ".join(self.vary) or "none") + ")")
        return out


def write_meta(directory: Path, meta: CampaignMeta) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    tmp = directory / (CAMPAIGN_FILE + ".tmp")
    tmp.write_text(json.dumps(meta.as_dict(), indent=2, sort_keys=True) + "\n")
    os.replace(tmp, directory / CAMPAIGN_FILE)


def read_meta(directory: Path) -> CampaignMeta:
    path = directory / CAMPAIGN_FILE
    try:
        data = json.loads(path.read_text())
        if data.get("schema") != META_SCHEMA:
            raise ValueError(f"schema {data.get('schema')!r}, not {META_SCHEMA}")
        return CampaignMeta(str(data["plan_path"]), str(data["plan_sha256"]), str(data["plan"]),
                            int(data["seed"]), int(data["trials"]), tuple(data["vary"]))
    except FileNotFoundError:
        raise CampaignUsageError(f"{directory}: not a campaign directory (no "
                                 f"{CAMPAIGN_FILE})") from None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise CampaignUsageError(f"{path}: cannot be read: {exc}") from None


def read_records(directory: Path) -> list[TrialRecord]:
    """The records in ``directory``, each a line ended by its newline: what follows the last
    newline is a write a kill interrupted, dropped even when it parses (``RecordWriter``
    cuts it off, so a resume flies that trial again). A damaged line elsewhere is an error
    (something else wrote there)."""
    path = directory / RECORDS_FILE
    if not path.exists():
        return []
    *lines, _partial = path.read_bytes().split(b"\n")
    records = []
    for i, raw in enumerate(lines):
        if not raw.strip():
            continue
        try:
            records.append(TrialRecord.from_json(raw.decode()))
        except (ValueError, TypeError, UnicodeDecodeError):
            raise CampaignError(f"{path}: line {i + 1} is not a trial record") from None
    return records


class RecordWriter:
    """Appends records to ``records.jsonl``, each flushed and fsynced before ``write``
    returns; first cuts off a partial last line, so the next record starts on its own."""

    def __init__(self, directory: Path) -> None:
        path = directory / RECORDS_FILE
        if path.exists():
            data = path.read_bytes()
            keep = data.rfind(b"\n") + 1
            if keep != len(data):
                with path.open("r+b") as f:
                    f.truncate(keep)
        self._file: TextIO = path.open("a", encoding="utf-8")

    def write(self, record: TrialRecord) -> None:
        self._file.write(record.to_json() + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> RecordWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
