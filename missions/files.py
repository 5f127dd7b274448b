"""Files: read, validate, save and convert plans; the format read is the file's content's.

| extensions | format | holds |
| --- | --- | --- |
| ``.toml`` | the amphibious plan (docs/missions.md) | a whole plan |
| ``.waypoints``, ``.txt``, ``.mission`` | QGC WPL 110 (ArduPilot, MAVProxy) | one mission |
| ``.plan`` | QGroundControl plan (JSON) | one mission; the fence zones, rally points |

**Reading** sniffs the content (``sniff``): a first line "QGC WPL ..." is a waypoints file, a
JSON object a QGroundControl plan, a ``[metadata]`` or ``[[phases]]`` table a TOML plan,
whatever the extension says; where the content and the extension disagree the content wins,
with one warning. A ``.txt`` (or ``.waypoints``, ``.mission``) that is none of these is one
error. A mission file becomes a one-phase plan (``missions.translate.plan_from_items``): its
medium is inferred (aquatic if it goes below the surface without aerial items) and an
aquatic mission starts afloat where it begins.

Two levels of problem: a file that cannot be read or translated (bad syntax, a field that is
not a number, an unusable home) raises PlanError from every function here; a plan that reads
but breaks a planning rule (the battery budget, the depth limit, a command the vehicle does
not fly) raises from ``validate``, ``load`` and a strict ``save``, and is only reported by
``read`` and ``convert`` (``convert`` writes the file all the same: it changes a format, not
a mission). The vehicle's packs may be stated (``vehicle=VehicleOptions(...)``,
``missions.vehicles``) for files that do not say them.

**Writing** goes by the target's extension (``format_of``): ``.txt``, ``.mission`` and
``.waypoints`` get QGC WPL 110. A plan with several phases written to a one-mission format
gives one file per phase, ``NAME.phaseI-PHASENAME.EXT``, unless ``phase`` picks one.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from missions.check import Report, check
from missions.errors import Issue, PathKey, PlanError, Severity
from missions.limits import MISSION_MAX_ITEMS, too_big
from missions.model import Domain, Fence, Plan, RallyPoint
from missions.qgcplan import dumps_qgc_plan, loads_qgc_document, loads_qgc_plan
from missions.tomlio import dumps_toml, loads_toml
from missions.translate import PhaseMission, keep_exact, plan_from_items, to_missions
from missions.vehicles import VehicleOptions
from missions.wpl import dumps_wpl, read_wpl
from protocols.mission import MissionItem

__all__ = ["FORMATS", "Conversion", "WriteError", "convert", "convert_file", "file_format",
           "format_of", "load", "loads", "read", "reads", "save", "sniff", "validate"]

FORMATS = {".toml": "toml", ".waypoints": "wpl", ".txt": "wpl", ".mission": "wpl",
           ".plan": "qgc"}
_NAMES = {"toml": "a TOML plan", "wpl": "a QGC WPL 110 waypoints file",
          "qgc": "a QGroundControl plan (JSON)"}
_TOML_TABLE = re.compile(r"^[ \t]*\[\[?[ \t]*(metadata|phases|vehicles?|home|world|start)"
                         r"[ \t]*\]", re.MULTILINE)


class WriteError(PlanError):
    """A file could not be written (the command lines' exit status 1: the operation failed,
    not the input)."""


def format_of(path: str | Path) -> str:
    """"toml", "wpl" or "qgc" from the file's extension (what writing it gives); PlanError
    for any other."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        known = ", ".join(FORMATS)
        raise PlanError([Issue(f"unknown file type {suffix or '(no extension)'!r}: the "
                               f"format is chosen by the extension, one of {known}",
                               source=str(path))])
    return FORMATS[suffix]


def sniff(text: str, path: str | Path) -> tuple[str, tuple[Issue, ...]]:
    """The format of ``text`` (read from ``path``) by its content, and a warning if that is
    not what the extension says. PlanError if the content is no format's."""
    source = str(path)
    suffix = Path(path).suffix.lower()
    by_name = FORMATS.get(suffix)
    head = text.lstrip("\ufeff \t\r\n")
    first = head.splitlines()[0].strip() if head else ""
    content: str | None = None
    if first.startswith("QGC WPL"):
        content = "wpl"
    elif head.startswith("{"):
        content = "qgc"
    elif _TOML_TABLE.search(text):
        content = "toml"
    if content is None:
        if by_name in ("toml", "qgc"):
            return by_name, ()  # its parser says what is wrong with it
        shown = repr(first[:40] + ("..." if len(first) > 40 else "")) if first else \
            "empty" if not head else "blank"
        if by_name == "wpl":
            raise PlanError([Issue(
                f"not a mission file: a {suffix} mission is QGC WPL 110 text, as ArduPilot, "
                f"MAVProxy and Mission Planner write it (its first line 'QGC WPL 110'), but "
                f"the first line is {shown}", line=1, source=source)])
        known = ", ".join(FORMATS)
        raise PlanError([Issue(f"unknown file type {suffix or '(no extension)'!r}, and the "
                               "content is none of QGC WPL 110, a QGroundControl plan or a "
                               f"TOML plan: give one of {known}", source=source)])
    if by_name is not None and by_name != content:
        return content, (Issue(f"the file's content is {_NAMES[content]}, not "
                               f"{_NAMES[by_name]} as its extension {suffix} says: read as "
                               f"{_NAMES[content]}", line=1, source=source,
                               severity=Severity.WARNING),)
    return content, ()


def _read(path: str | Path) -> str:
    source = str(path)
    try:
        # the size first: a plan is never more than MAX_PLAN_BYTES, and a bigger file is
        # not read into memory to find that out
        big = too_big(Path(path).stat().st_size, source)
        if big is not None:
            raise big
        # as bytes: the line ends are kept as the file has them (a CRLF file is said once)
        # (and a byte-order mark, which Windows editors write, dropped)
        return Path(path).read_bytes().decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        raise PlanError([Issue(f"cannot read the file: not UTF-8 text ({exc.reason} at byte "
                               f"{exc.start})", source=source)]) from None
    except FileNotFoundError:
        from missions.ready import ready_plans

        names = ", ".join(ready_plans())
        raise PlanError([Issue(f"cannot read the file: there is no such file (a ready plan "
                               f"may be named instead: {names})", source=source)]) from None
    except OSError as exc:
        raise PlanError([Issue(f"cannot read the file: {exc.strerror or exc}",
                               source=source)]) from None


def read(path: str | Path, *, medium: Domain | None = None, local: bool = False,
         vehicle: VehicleOptions | None = None) -> Report:
    """Read ``path`` into a plan and check it: the report, its issues the planning rules'
    errors and warnings. PlanError only if the file cannot be read or translated."""
    text = _read(path)
    fmt, said = sniff(text, path)
    report = reads(text, fmt, source=str(path), medium=medium, local=local,
                   name=Path(path).stem, vehicle=vehicle, strict=False, warnings=said)
    return report


def validate(path: str | Path, *, medium: Domain | None = None, local: bool = False,
             vehicle: VehicleOptions | None = None) -> Report:
    """Load and check the plan in ``path``: the report (plan, warnings, estimate) if it is
    valid; PlanError with every problem otherwise."""
    report = read(path, medium=medium, local=local, vehicle=vehicle)
    if not report.ok:
        raise PlanError(report.issues)
    return report


def load(path: str | Path, *, medium: Domain | None = None, local: bool = False,
         vehicle: VehicleOptions | None = None) -> Plan:
    """The valid plan in ``path`` (PlanError listing every problem if it is not one)."""
    return validate(path, medium=medium, local=local, vehicle=vehicle).plan


def loads(text: str, fmt: str, *, source: str | None = None, medium: Domain | None = None,
          local: bool = False, name: str = "imported",
          vehicle: VehicleOptions | None = None) -> Report:
    """``validate`` for text already read: ``fmt`` is "toml", "wpl" or "qgc". ``medium``
    and ``local`` apply to mission files (the phase's medium if it cannot be inferred;
    north/east positions instead of latitude/longitude)."""
    return reads(text, fmt, source=source, medium=medium, local=local, name=name,
                 vehicle=vehicle)


def reads(text: str, fmt: str, *, source: str | None = None, medium: Domain | None = None,
          local: bool = False, name: str = "imported", vehicle: VehicleOptions | None = None,
          strict: bool = True, warnings: Sequence[Issue] = ()) -> Report:
    """``loads``, or with ``strict=False`` ``read``: the planning rules' errors in the
    report rather than raised. ``warnings``: the reading's own, to report with the rest."""
    big = too_big(len(text.encode("utf-8", "surrogatepass")), source)
    if big is not None:  # (text that did not come from a file: the same limit)
        raise big
    adjust = vehicle.apply if vehicle is not None and not vehicle.empty else None
    if fmt == "toml":
        report = loads_toml(text, source, adjust=adjust, strict=strict)
        return replace(report, issues=(*warnings, *report.issues)) if warnings else report
    said = list(warnings)
    fence: Fence | None = None
    rally: tuple[RallyPoint, ...] = ()
    if fmt == "wpl":
        wpl = read_wpl(text, source)
        items = wpl.items
        said += wpl.warnings
        locate = _line_locator(source, wpl.lines)
    elif fmt == "qgc":
        doc = loads_qgc_document(text, source, local=local)
        items, fence, rally = doc.items, doc.fence, doc.rally
        said += doc.warnings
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
    if rally:  # RTL goes to the nearest rally point: "here" after it may be elsewhere
        plan = keep_exact(plan, [items])
    if adjust is not None:
        plan = adjust(plan)
    report = check(plan)
    missions = _safe_missions(plan)
    issues = [*(locate(i) for i in said),
              *(locate(_to_item_path(i, missions)) for i in report.issues)]
    if strict and not report.ok:
        raise PlanError(issues)
    return Report(plan, tuple(issues), report.estimate)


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
    speed = phase.speeds.speed_m_s or (3.0 if mission.medium is Domain.AERIAL else 0.25)
    # the fence and rally points are the whole plan's: every phase's file carries them
    return dumps_qgc_plan(mission.items, cruise_speed_m_s=speed, hover_speed_m_s=speed,
                          fence=plan.fence, rally=plan.rally, home=plan.home)


def save(plan: Plan, path: str | Path, *, phase: int | None = None,
         strict: bool = True) -> tuple[Path, ...]:
    """Write ``plan`` to ``path`` in the format of its extension; return the files written.
    The plan must pass ``check`` (so whatever is written loads back) unless ``strict`` is
    False (``convert``: a plan with planning errors is written, if it can be translated).
    For one-mission formats: ``phase`` writes that phase alone; otherwise a one-phase plan
    goes to ``path`` and a longer one to one file per phase (``phase_paths``)."""
    path = Path(path)
    fmt = format_of(path)
    if strict:
        report = check(plan)
        if not report.ok:
            raise PlanError(report.issues)
    if fmt == "toml":
        if phase is not None:
            raise PlanError([Issue("a .toml file holds the whole plan: a phase can only be "
                                   "picked for a mission file (.waypoints, .txt, .mission, "
                                   ".plan)", source=str(path))])
        try:
            text = dumps_toml(plan)
        except ValueError as exc:
            raise PlanError([Issue(f"cannot write the plan as TOML: {exc}",
                                   source=str(path))]) from None
        _write(path, text)
        return (path,)
    try:
        missions = to_missions(plan)
    except ValueError as exc:
        raise PlanError([Issue(f"cannot translate the plan to MAVLink: {exc}",
                               source=str(path))]) from None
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
        raise WriteError([Issue(f"cannot write the file: {exc.strerror or exc}",
                                source=str(path))]) from None


@dataclass(frozen=True)
class Conversion:
    """What ``convert_file`` did: the files it wrote, and the plan's problems (the planning
    rules' errors and warnings: reported, not refused, since converting changes a format,
    not a mission)."""

    written: tuple[Path, ...]
    issues: tuple[Issue, ...]
    report: Report


def convert_file(source: str | Path, target: str | Path, *, phase: int | None = None,
                 medium: Domain | None = None, local: bool = False,
                 vehicle: VehicleOptions | None = None) -> Conversion:
    """Read ``source``, write it as ``target``'s format. PlanError only if it cannot be read,
    translated or written (WriteError for the last)."""
    format_of(target)  # a target nobody can write is said before the source is read
    report = read(source, medium=medium, local=local, vehicle=vehicle)
    written = save(report.plan, target, phase=phase, strict=False)
    return Conversion(written, report.issues, report)


def convert(source: str | Path, target: str | Path, *, phase: int | None = None,
            medium: Domain | None = None, local: bool = False,
            vehicle: VehicleOptions | None = None) -> tuple[Path, ...]:
    """``convert_file``'s files written (its planning problems dropped)."""
    return convert_file(source, target, phase=phase, medium=medium, local=local,
                        vehicle=vehicle).written


def file_format(path: str | Path) -> str:
    """The format of the file at ``path`` by its content ("toml", "wpl" or "qgc"), as ``read``
    decides it; PlanError if it cannot be read or is no format's."""
    return sniff(_read(path), path)[0]


def mission_items(path: str | Path) -> tuple[MissionItem, ...]:
    """The raw items of a mission file (.waypoints, .txt, .mission, .plan: by its content),
    unchecked as a plan (for tools that only move missions about)."""
    text = _read(path)
    fmt, _ = sniff(text, path)
    if fmt == "wpl":
        return read_wpl(text, str(path)).items
    if fmt == "qgc":
        return loads_qgc_plan(text, str(path))
    raise ValueError("a .toml file holds a plan, not one mission: use load and to_missions")
