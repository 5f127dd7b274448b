"""Files: load, validate, save and convert plans, the format chosen by the extension.

| extension | format | holds |
| --- | --- | --- |
| ``.toml`` | the amphibious plan (docs/missions.md) | a whole plan |
| ``.waypoints`` | QGC WPL 110 | one mission: one phase |
| ``.plan`` | QGroundControl plan (JSON) | one mission: one phase; the fence zones, rally points |

Loading always checks: a file gives a valid plan or raises one PlanError listing every
problem, each with the file and line (or the item) it is about. A mission file becomes a
one-phase plan (``missions.translate.plan_from_items``): its medium is inferred (aquatic if it
goes below the surface without aerial items) and an aquatic mission starts afloat at home.

Saving a plan with several phases to a one-mission format writes one file per phase,
``NAME.phaseI.EXT``, unless ``phase`` picks one.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from missions.check import Report, check
from missions.errors import Issue, PathKey, PlanError
from missions.limits import MISSION_MAX_ITEMS, too_big
from missions.model import Medium, Plan
from missions.qgcplan import dumps_qgc_plan, loads_qgc_document, loads_qgc_plan
from missions.tomlio import dumps_toml, loads_toml
from missions.translate import PhaseMission, plan_from_items, to_missions
from missions.wpl import dumps_wpl, loads_wpl
from protocols.mission import MissionItem

__all__ = ["FORMATS", "convert", "format_of", "load", "loads", "save", "validate"]

FORMATS = {".toml": "toml", ".waypoints": "wpl", ".plan": "qgc"}


def format_of(path: str | Path) -> str:
    """"toml", "wpl" or "qgc" from the file's extension; PlanError for any other."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        known = ", ".join(FORMATS)
        raise PlanError([Issue(f"unknown file type {suffix or '(no extension)'!r}: the "
                               f"format is chosen by the extension, one of {known}",
                               source=str(path))])
    return FORMATS[suffix]


def _read(path: str | Path) -> str:
    try:
        # the size first: a plan is never more than MAX_PLAN_BYTES, and a bigger file is
        # not read into memory to find that out
        big = too_big(Path(path).stat().st_size, str(path))
        if big is not None:
            raise big
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise PlanError([Issue(f"cannot read the file: not UTF-8 text ({exc.reason} at byte "
                               f"{exc.start})", source=str(path))]) from None
    except OSError as exc:
        raise PlanError([Issue(f"cannot read the file: {exc.strerror or exc}",
                               source=str(path))]) from None


def validate(path: str | Path, *, medium: Medium | None = None,
             local: bool = False) -> Report:
    """Load and check the plan in ``path``: the report (plan, warnings, estimate) if it is
    valid; PlanError with every problem otherwise."""
    return loads(_read(path), format_of(path), source=str(path), medium=medium, local=local,
                 name=Path(path).stem)


def load(path: str | Path, *, medium: Medium | None = None, local: bool = False) -> Plan:
    """The valid plan in ``path`` (PlanError listing every problem if it is not one)."""
    return validate(path, medium=medium, local=local).plan


def loads(text: str, fmt: str, *, source: str | None = None, medium: Medium | None = None,
          local: bool = False, name: str = "imported") -> Report:
    """``validate`` for text already read: ``fmt`` is "toml", "wpl" or "qgc". ``medium``
    and ``local`` apply to mission files (the phase's medium if it cannot be inferred;
    north/east positions instead of latitude/longitude)."""
    big = too_big(len(text.encode("utf-8", "surrogatepass")), source)
    if big is not None:  # (text that did not come from a file: the same limit)
        raise big
    if fmt == "toml":
        return loads_toml(text, source)
    fence, rally = None, ()
    if fmt == "wpl":
        items, lines = loads_wpl(text, source)
        locate = _line_locator(source, lines)
    elif fmt == "qgc":
        doc = loads_qgc_document(text, source, local=local)
        items, fence, rally = doc.items, doc.fence, doc.rally
        locate = _json_locator(source)
    else:
        raise ValueError(f"unknown format {fmt!r}")
    if len(items) > MISSION_MAX_ITEMS:  # before plan_from_items and check walk them all
        raise PlanError([Issue(f"the mission has {len(items)} items (home included): the "
                               f"vehicle stores at most {MISSION_MAX_ITEMS}, so it could not "
                               "be uploaded", ("items",), source=source)])
    try:
        plan = plan_from_items(items, name=name, medium=medium, local=local)
    except PlanError as exc:
        raise PlanError([locate(i) for i in exc.issues]) from None
    plan = replace(plan, fence=fence, rally=rally)
    report = check(plan)
    if not report.ok:
        missions = _safe_missions(plan)
        raise PlanError([locate(_to_item_path(i, missions)) for i in report.issues])
    return report


def _safe_missions(plan: Plan) -> tuple[PhaseMission, ...] | None:
    try:
        return to_missions(plan)
    except ValueError:
        return None


def _to_item_path(issue: Issue, missions: tuple[PhaseMission, ...] | None) -> Issue:
    """A check issue about ``phases[0].items[j]`` re-pointed at the mission's seq."""
    path = issue.path
    if missions and path[:1] == ("phases",) and len(path) >= 4 and path[2] == "items":
        seq = missions[0].seq_of(int(path[3]))
        return Issue(issue.message, ("items", seq), None, None, issue.source, issue.severity)
    if path[:1] == ("home",):
        return Issue(issue.message, ("items", 0), None, None, issue.source, issue.severity)
    return issue


def _line_locator(source: str | None, lines: Sequence[int]) -> Callable[[Issue], Issue]:
    def locate(issue: Issue) -> Issue:
        line = None
        if issue.path[:1] == ("items",) and len(issue.path) > 1:
            seq = int(issue.path[1])
            if 0 <= seq < len(lines):
                line = lines[seq]
        return issue.located(source, line)
    return locate


# the plan's paths of the fence and rally points -> the .plan file's
_JSON_PLACES: dict[str, PathKey] = {"polygon": ("geoFence", "polygons"),
                                    "circle": ("geoFence", "circles"),
                                    "points": ("polygon",), "center": ("circle", "center")}


def _json_locator(source: str | None) -> Callable[[Issue], Issue]:
    def locate(issue: Issue) -> Issue:
        path: PathKey = issue.path
        if path[:1] == ("items",) and len(path) > 1:
            seq = int(path[1])
            path = ("mission", "plannedHomePosition") if seq == 0 else (
                "mission", "items", seq - 1)
        elif path[:1] == ("fence",):
            path = tuple(q for part in path[1:] for q in (
                _JSON_PLACES.get(part, (part,)) if isinstance(part, str) else (part,))
            ) or ("geoFence",)
        elif path[:1] == ("rally",):
            path = ("rallyPoints", "points", *path[1:])
        return Issue(issue.message, path, issue.key, issue.line, issue.source or source,
                     issue.severity)
    return locate


# -- writing ----------------------------------------------------------------------------------


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-") or "phase"


def phase_paths(path: Path, plan: Plan) -> list[Path]:
    """Where ``save`` puts each phase of a several-phase plan in a one-mission format."""
    return [path.with_name(f"{path.stem}.phase{i}-{_slug(p.name)}{path.suffix}")
            for i, p in enumerate(plan.phases)]


def _mission_text(fmt: str, mission: PhaseMission, plan: Plan) -> str:
    if fmt == "wpl":
        return dumps_wpl(mission.items)
    phase = plan.phases[mission.index]
    speed = phase.speeds.speed_m_s or (3.0 if mission.medium is Medium.AERIAL else 0.25)
    # the fence and rally points are the whole plan's: every phase's file carries them
    return dumps_qgc_plan(mission.items, cruise_speed_m_s=speed, hover_speed_m_s=speed,
                          fence=plan.fence, rally=plan.rally, home=plan.home)


def save(plan: Plan, path: str | Path, *, phase: int | None = None) -> tuple[Path, ...]:
    """Write ``plan`` to ``path`` in the format of its extension; return the files written.
    The plan must pass ``check`` (so whatever is written loads back). For .waypoints and
    .plan: ``phase`` writes that phase alone; otherwise a one-phase plan goes to ``path`` and
    a longer one to one file per phase (``phase_paths``)."""
    path = Path(path)
    fmt = format_of(path)
    report = check(plan)
    if not report.ok:
        raise PlanError(report.issues)
    if fmt == "toml":
        if phase is not None:
            raise PlanError([Issue("a .toml file holds the whole plan: a phase can only be "
                                   "picked for .waypoints or .plan", source=str(path))])
        _write(path, dumps_toml(plan))
        return (path,)
    missions = to_missions(plan)
    if phase is not None:
        if not 0 <= phase < len(missions):
            raise PlanError([Issue(f"phase {phase} does not exist: the plan has phases 0.."
                                   f"{len(missions) - 1}", source=str(path))])
        _write(path, _mission_text(fmt, missions[phase], plan))
        return (path,)
    if len(missions) == 1:
        _write(path, _mission_text(fmt, missions[0], plan))
        return (path,)
    targets = phase_paths(path, plan)
    for target, mission in zip(targets, missions, strict=True):
        _write(target, _mission_text(fmt, mission, plan))
    return tuple(targets)


def _write(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise PlanError([Issue(f"cannot write the file: {exc.strerror or exc}",
                               source=str(path))]) from None


def convert(source: str | Path, target: str | Path, *, phase: int | None = None,
            medium: Medium | None = None, local: bool = False) -> tuple[Path, ...]:
    """Read ``source`` (checked), write it as ``target``'s format; the files written."""
    plan = load(source, medium=medium, local=local)
    return save(plan, target, phase=phase)


def mission_items(path: str | Path) -> tuple[MissionItem, ...]:
    """The raw items of a .waypoints or .plan file, unchecked as a plan (for tools that only
    move missions about)."""
    fmt = format_of(path)
    text = _read(path)
    if fmt == "wpl":
        return loads_wpl(text, str(path))[0]
    if fmt == "qgc":
        return loads_qgc_plan(text, str(path))
    raise ValueError("a .toml file holds a plan, not one mission: use load and to_missions")
