"""Amphibious mission plans: a TOML format, its checks, MAVLink translation and interchange.

A plan (``Plan``, frozen dataclasses in ``missions.model``) is metadata, the vehicle(s), home,
where the vehicle starts, the world (water type and region), the ground antennas per band,
constraints and ordered phases, each aerial or aquatic, each one MAVLink mission. The format
and its rules are documented in docs/missions.md.

- ``load(path)`` / ``validate(path)``: read a TOML plan, a QGC WPL 110 file (.waypoints,
  .txt, .mission) or a QGroundControl .plan (the format by the file's content) into a valid
  plan (``validate`` also returns warnings and the time and battery estimate), or raise one
  ``PlanError`` listing every problem, each located by file and line or by phase and item;
  ``read(path)`` reports the planning rules' errors instead of raising them. ``vehicle=``
  states the packs (``missions.vehicles``).
- ``check(plan)``: the same rules for a plan built in code, returning a ``Report``.
- ``estimate(plan)``: the path, timing and battery use of each phase and item.
- ``to_missions(plan)``: each phase as the MAVLink items (``protocols.mission.MissionItem``,
  item 0 home, MISSION_ITEM_INT conventions) and mode the ground station uploads;
  ``phases_from_missions`` / ``plan_from_items`` go back.
- ``fence_items(plan)`` / ``rally_items(plan)`` / ``fence_params(plan)``: the plan's geofence
  and rally points as ArduPilot's FENCE and RALLY item lists and FENCE_* parameters;
  ``fence_from_items`` / ``rally_from_items`` go back (``missions.fence``).
- ``save(plan, path)`` / ``convert(src, dst)`` / ``convert_file`` / ``dumps_toml``: writing;
  convert writes whatever it can translate, the planning problems as ``Conversion.issues``.
- ``ready_plans()`` / ``load_ready(name)``: the paper's applications, shipped in
  ``missions/plans/``.

This package holds no MAVLink I/O: uploading and flying are the ground station's.
"""

from missions.check import LINK_RANGE_2G4_M, Report, check
from missions.errors import Issue, PlanError, Severity
from missions.estimate import PlanEstimate, battery_model, estimate
from missions.fence import (
    fence_from_items,
    fence_items,
    fence_params,
    rally_from_items,
    rally_items,
)
from missions.files import (
    Conversion,
    WriteError,
    convert,
    convert_file,
    file_format,
    format_of,
    load,
    loads,
    mission_items,
    read,
    reads,
    save,
    sniff,
    validate,
)
from missions.model import (
    NE,
    Antenna,
    Band,
    ChangeSpeed,
    Command,
    Constraints,
    Delay,
    Dive,
    Domain,
    Fence,
    FenceAction,
    FenceCircle,
    FencePolygon,
    Item,
    Jump,
    Land,
    LatLon,
    Loiter,
    Metadata,
    Phase,
    Plan,
    Position,
    RallyPoint,
    ReturnToLaunch,
    Speeds,
    StartMedium,
    Surface,
    Takeoff,
    Vehicle,
    Waypoint,
    World,
)
from missions.qgcplan import QgcPlanFile, dumps_qgc_plan, loads_qgc_document, loads_qgc_plan
from missions.ready import load_ready, ready_plans, resolve_plan
from missions.tomlio import dumps_toml, loads_toml
from missions.translate import (
    AQUA_AUTO,
    AUTO,
    PhaseMission,
    phase_from_items,
    phases_from_missions,
    plan_from_items,
    to_missions,
)
from missions.vehicles import (
    VehicleOptions,
    add_vehicle_options,
    load_vehicle_file,
    vehicle_options,
)
from missions.wpl import WplFile, dumps_wpl, loads_wpl, read_wpl

__all__ = [
    "AQUA_AUTO",
    "AUTO",
    "LINK_RANGE_2G4_M",
    "NE",
    "Antenna",
    "Band",
    "ChangeSpeed",
    "Command",
    "Constraints",
    "Conversion",
    "Delay",
    "Dive",
    "Domain",
    "Fence",
    "FenceAction",
    "FenceCircle",
    "FencePolygon",
    "Issue",
    "Item",
    "Jump",
    "Land",
    "LatLon",
    "Loiter",
    "Metadata",
    "Phase",
    "PhaseMission",
    "Plan",
    "PlanError",
    "PlanEstimate",
    "Position",
    "QgcPlanFile",
    "RallyPoint",
    "Report",
    "ReturnToLaunch",
    "Severity",
    "Speeds",
    "StartMedium",
    "Surface",
    "Takeoff",
    "Vehicle",
    "VehicleOptions",
    "Waypoint",
    "World",
    "WplFile",
    "WriteError",
    "add_vehicle_options",
    "battery_model",
    "check",
    "convert",
    "convert_file",
    "dumps_qgc_plan",
    "dumps_toml",
    "dumps_wpl",
    "estimate",
    "fence_from_items",
    "fence_items",
    "fence_params",
    "file_format",
    "format_of",
    "load",
    "load_ready",
    "load_vehicle_file",
    "loads",
    "loads_qgc_document",
    "loads_qgc_plan",
    "loads_toml",
    "loads_wpl",
    "mission_items",
    "phase_from_items",
    "phases_from_missions",
    "plan_from_items",
    "rally_from_items",
    "rally_items",
    "read",
    "read_wpl",
    "reads",
    "ready_plans",
    "resolve_plan",
    "save",
    "sniff",
    "to_missions",
    "validate",
    "vehicle_options",
]
