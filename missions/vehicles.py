"""The vehicle a command line states for a plan: its packs, from options or a vehicle file.

A mission file (.waypoints, .txt, .plan) says nothing of the vehicle, so it is checked with
the paper's packs (400 mAh in the air, 120 mAh in the water) unless the user states others:

- ``--aerial-mah MAH`` and ``--aquatic-mah MAH``: the packs' rated capacities;
- ``--vehicle FILE``: a small TOML file with the plan format's ``[vehicle]`` table (any of
  ``name``, ``sysid``, ``max_depth_m``, ``aerial_battery_mah``, ``aquatic_battery_mah``,
  units as in a plan: ``aerial_battery = "2.2 Ah"``)::

      # my-vehicle.toml
      [vehicle]
      name = "amphib-2"
      aerial_battery_mah = 2200
      aquatic_battery_mah = 300
      max_depth_m = 5.0

The keys given replace the plan's vehicle's; the others stay. A plan with one vehicle gets
them; in a plan with several, the file names the vehicle (``name``) it is about. The
``--aerial-mah``/``--aquatic-mah`` options apply after the file, to every vehicle.

For other command lines (``amphib-gcs check`` and ``fly`` may take the same options):
``add_vehicle_options(parser)`` adds them, ``vehicle_options(args)`` reads them, and
``VehicleOptions.apply(plan)`` gives the plan with them; ``missions.files.validate``,
``read`` and ``convert`` take ``vehicle=`` too.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TypeVar

from missions.errors import Issue, PlanError
from missions.model import Plan

__all__ = ["VehicleOptions", "add_vehicle_options", "load_vehicle_file", "vehicle_options"]

_T = TypeVar("_T")

_KEYS = ("name", "sysid", "max_depth_m", "aerial_battery_mah", "aquatic_battery_mah")


@dataclass(frozen=True)
class VehicleOptions:
    """What a command line says of the vehicle (None: keep the plan's)."""

    name: str | None = None
    sysid: int | None = None
    max_depth_m: float | None = None
    aerial_battery_mah: float | None = None
    aquatic_battery_mah: float | None = None
    #: the packs from --aerial-mah / --aquatic-mah: every vehicle's, after the file's
    all_aerial_mah: float | None = None
    all_aquatic_mah: float | None = None
    source: str | None = None  # the vehicle file, for messages

    @property
    def empty(self) -> bool:
        return all(getattr(self, k) is None for k in (*_KEYS, "all_aerial_mah",
                                                      "all_aquatic_mah"))

    def apply(self, plan: Plan) -> Plan:
        """``plan`` with this vehicle's values (PlanError if the vehicle file names none of
        the plan's vehicles, with several to choose from)."""
        if self.empty:
            return plan
        vehicles = list(plan.vehicles)
        phases = plan.phases
        given = any(getattr(self, k) is not None for k in _KEYS)
        if given and vehicles:
            names = [v.name for v in vehicles]
            if self.name is not None and self.name in names:
                k = names.index(self.name)
            elif len(vehicles) == 1:
                k = 0
            else:
                shown = ", ".join(repr(n) for n in names)
                raise PlanError([Issue(f"the plan has {len(vehicles)} vehicles ({shown}): the "
                                       "vehicle file must name the one it is about (name = "
                                       "\"...\")", ("vehicle",), "name", source=self.source)])
            old = vehicles[k]
            vehicles[k] = replace(
                old, name=_or(self.name, old.name), sysid=_or(self.sysid, old.sysid),
                max_depth_m=_or(self.max_depth_m, old.max_depth_m),
                aerial_battery_mah=_or(self.aerial_battery_mah, old.aerial_battery_mah),
                aquatic_battery_mah=_or(self.aquatic_battery_mah, old.aquatic_battery_mah))
            if vehicles[k].name != old.name:  # renamed: the phases that named it follow
                phases = tuple(replace(p, vehicle=vehicles[k].name)
                               if p.vehicle == old.name else p for p in phases)
        if self.all_aerial_mah is not None or self.all_aquatic_mah is not None:
            vehicles = [replace(v, aerial_battery_mah=_or(self.all_aerial_mah,
                                                          v.aerial_battery_mah),
                                aquatic_battery_mah=_or(self.all_aquatic_mah,
                                                        v.aquatic_battery_mah))
                        for v in vehicles]
        return replace(plan, vehicles=tuple(vehicles), phases=phases)


def _or(given: _T | None, kept: _T) -> _T:
    return kept if given is None else given


def load_vehicle_file(path: str | Path) -> VehicleOptions:
    """The ``[vehicle]`` table of a vehicle file (PlanError listing every problem)."""
    from missions.tomlio import loads_vehicle

    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise PlanError([Issue(f"cannot read the vehicle file: {exc.strerror or exc}",
                               source=source)]) from None
    except UnicodeDecodeError:
        raise PlanError([Issue("cannot read the vehicle file: not UTF-8 text",
                               source=source)]) from None
    return VehicleOptions(**loads_vehicle(text, source), source=source)


def _mah(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of mAh") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: a pack's capacity is a positive number "
                                         "of mAh")
    return value


def add_vehicle_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--aerial-mah``, ``--aquatic-mah`` and ``--vehicle`` to ``parser``."""
    group = parser.add_argument_group(
        "the vehicle", "a mission file says nothing of the vehicle: it is checked with the "
        "paper's packs (400 and 120 mAh) unless these say otherwise (they replace a plan's "
        "own)")
    group.add_argument("--aerial-mah", type=_mah, metavar="MAH", default=None,
                       help="the aerial pack's rated capacity, mAh")
    group.add_argument("--aquatic-mah", type=_mah, metavar="MAH", default=None,
                       help="the aquatic pack's rated capacity, mAh")
    group.add_argument("--vehicle", metavar="FILE", default=None,
                       help="a TOML file with a [vehicle] table as in a plan (name, sysid, "
                            "max_depth_m, aerial_battery_mah, aquatic_battery_mah)")


def vehicle_options(args: argparse.Namespace) -> VehicleOptions:
    """The options ``add_vehicle_options`` added, read (PlanError if the file is bad)."""
    base = (load_vehicle_file(args.vehicle) if getattr(args, "vehicle", None)
            else VehicleOptions())
    return replace(base, all_aerial_mah=getattr(args, "aerial_mah", None),
                   all_aquatic_mah=getattr(args, "aquatic_mah", None))
