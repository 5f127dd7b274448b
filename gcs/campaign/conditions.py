"""A campaign's conditions: what ``--vary`` names, and the draw of one trial's values.

The grammar: ``--vary KEY=VALUES``, repeatable, each key at most once. VALUES is a range
``LO:HI`` (drawn uniformly, ``LO <= HI``), one number (fixed), or, for ``fluid``, choices
``a,b,...`` (drawn with equal odds). The keys:

=================== ======================================================================
current_speed_m_s   the water current's speed, m/s (>= 0); default: the plan world's (none)
current_dir_deg     the direction the current flows towards, degrees from north; default 0
fluid               the water: fresh, brackish, sea, for a plan whose world has water (the
                    river or open_water preset, or a water_polygon) of a water fluid; a plan
                    in oil or on dry land without water cannot vary it. Default: the plan's
aerial_pack         the aerial pack fitted, as a factor of the plan's declared capacity (> 0);
                    the vehicle's BATT_CAPACITY stays the label (a pack at 0.9 of its label)
aquatic_pack        the same for the aquatic pack (BATT2_CAPACITY stays the label)
mass                the vehicle's mass, as a factor of its nominal mass_kg (> 0)
faults_per_min      radio faults per minute of the plan's estimated duration (>= 0): each a
                    blackout or a degradation (extra dB of loss) on 2g4 or 40m, at a random
                    time within that duration; default 0 (no faults)
fault_s             a fault's length, s (> 0); default 1:10
fault_loss_db       a degradation's extra loss, dB (> 0); default 6:30
=================== ======================================================================

Every trial draws a SITL seed (sensor noise, fading) whatever is varied. Nothing varied:
the nominal flight, the plan's own values, no faults.

Reproducibility. Trial i's values come from ``numpy.random.SeedSequence([campaign_seed,
trial, key])``, one stream per key (its index in ``KEYS``), so trial i is the same on any
machine, in any order, and varying one more key leaves the others' values as they were.
Values are rounded (``_ROUND`` places) and the flight uses the rounded values: the record
holds exactly what was flown.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.campaign.errors import CampaignUsageError
from world.fluids import FLUIDS

__all__ = ["KEYS", "WATER_FLUIDS", "Choice", "Conditions", "Range", "VarySpec",
           "allowed_fluids", "check_plan", "draw", "parse_vary"]

#: The stream index of each key (never reorder: it is part of what trial i is).
KEYS = ("sitl_seed", "current_speed_m_s", "current_dir_deg", "fluid", "aerial_pack",
        "aquatic_pack", "mass", "faults_per_min", "fault_s", "fault_loss_db")
_VARIABLE = KEYS[1:]
#: The lower bound a key's numbers must respect, and whether it is open (> rather than >=).
_LOWER: dict[str, tuple[float, bool]] = {
    "current_speed_m_s": (0.0, False), "aerial_pack": (0.0, True), "aquatic_pack": (0.0, True),
    "mass": (0.0, True), "faults_per_min": (0.0, False), "fault_s": (0.0, True),
    "fault_loss_db": (0.0, True)}
_UPPER = {"fault_loss_db": 60.0, "fault_s": 3600.0, "current_speed_m_s": 10.0}
WATER_FLUIDS = tuple(n for n, f in FLUIDS.items() if f.relative_permittivity is None)
_DEFAULT_FAULT_S = (1.0, 10.0)
_DEFAULT_LOSS_DB = (6.0, 30.0)
_BANDS = ("2g4", "40m")
_ROUND = 4
_SITL_SEEDS = 2**31 - 1


@dataclass(frozen=True)
class Range:
    lo: float
    hi: float

    def text(self) -> str:
        """``repr`` of the bounds: the shortest text that parses back to the same floats, so
        a replay or a resume re-reads exactly the spec the campaign drew from."""
        return repr(self.lo) if self.lo == self.hi else f"{self.lo!r}:{self.hi!r}"


@dataclass(frozen=True)
class Choice:
    options: tuple[str, ...]

    def text(self) -> str:
        return ",".join(self.options)


@dataclass(frozen=True)
class VarySpec:
    """What a campaign varies: key -> ``Range`` or ``Choice`` (``parse_vary`` makes one)."""

    items: tuple[tuple[str, Range | Choice], ...] = ()

    def get(self, key: str) -> Range | Choice | None:
        return dict(self.items).get(key)

    def as_texts(self) -> list[str]:
        """The ``--vary`` arguments this spec is (sorted by key): what campaign.json keeps."""
        return [f"{k}={v.text()}" for k, v in sorted(self.items)]


def parse_vary(specs: Iterable[str]) -> VarySpec:
    """``["current_speed_m_s=0:0.4", "fluid=fresh,sea"]`` -> a ``VarySpec``;
    ``CampaignUsageError`` (one line) for an unknown key, a key given twice, a bad range."""
    items: dict[str, Range | Choice] = {}
    for spec in specs:
        key, sep, values = spec.partition("=")
        key, values = key.strip(), values.strip()
        if not sep or not key or not values:
            raise CampaignUsageError(f"--vary {spec!r}: write KEY=LO:HI, KEY=VALUE or "
                                     "fluid=a,b (keys: " + ", ".join(_VARIABLE) + ")")
        if key not in _VARIABLE:
            raise CampaignUsageError(f"--vary {spec!r}: unknown key {key!r} (choose from "
                                     + ", ".join(_VARIABLE) + ")")
        if key in items:
            raise CampaignUsageError(f"--vary {spec!r}: {key} is given twice")
        items[key] = _choice(spec, values) if key == "fluid" else _range(spec, key, values)
    return VarySpec(tuple(sorted(items.items())))


def _choice(spec: str, values: str) -> Choice:
    options = tuple(v.strip() for v in values.split(","))
    for v in options:
        if v not in WATER_FLUIDS:
            raise CampaignUsageError(f"--vary {spec!r}: unknown fluid {v!r} (choose from "
                                     + ", ".join(WATER_FLUIDS) + ")")
    if len(set(options)) != len(options):
        raise CampaignUsageError(f"--vary {spec!r}: a fluid is named twice")
    return Choice(options)


def _range(spec: str, key: str, values: str) -> Range:
    lo_text, sep, hi_text = values.partition(":")
    try:
        lo = float(lo_text)
        hi = float(hi_text) if sep else lo
    except ValueError:
        raise CampaignUsageError(f"--vary {spec!r}: {values!r} is not a number or a range "
                                 "LO:HI of numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise CampaignUsageError(f"--vary {spec!r}: the bounds must be finite numbers")
    if lo > hi:
        raise CampaignUsageError(f"--vary {spec!r}: the range's low end {lo:g} is above its "
                                 f"high end {hi:g}")
    bound = _LOWER.get(key)
    if bound is not None:
        floor, open_ = bound
        if lo < floor or (open_ and lo <= floor):
            raise CampaignUsageError(f"--vary {spec!r}: {key} must be {'>' if open_ else '>='} "
                                     f"{floor:g}, got {lo:g}")
    top = _UPPER.get(key)
    if top is not None and hi > top:
        raise CampaignUsageError(f"--vary {spec!r}: {key} must be at most {top:g}, got {hi:g}")
    return Range(lo, hi)


def allowed_fluids(has_water: bool, fluid: str) -> tuple[str, ...]:
    """The fluids a plan's trials may fly in: any water (fresh, brackish, sea) when the
    plan's world has water (a river or open water preset, or a water region of its own) and
    its fluid is a water; none otherwise (dry land has nothing to vary, an oil pipe is not a
    river)."""
    if not has_water or fluid not in WATER_FLUIDS:
        return ()
    return WATER_FLUIDS


def check_plan(spec: VarySpec, plan_name: str, has_water: bool, fluid: str) -> None:
    """``CampaignUsageError`` when the spec asks for what this plan cannot have."""
    choice = spec.get("fluid")
    if isinstance(choice, Choice):
        allowed = allowed_fluids(has_water, fluid)
        if not allowed:
            why = "dry land, no water" if not has_water else f"{fluid}, not water"
            raise CampaignUsageError(f"--vary fluid: plan {plan_name!r} cannot vary its fluid "
                                     f"(its world is {why})")
        bad = [f for f in choice.options if f not in allowed]
        if bad:
            raise CampaignUsageError(f"--vary fluid: plan {plan_name!r} allows "
                                     + ", ".join(allowed))


@dataclass(frozen=True)
class Conditions:
    """One trial's drawn values (None: the plan's own) and its radio faults (each a dict the
    fault client takes, plus its ``band`` and ``start_s``)."""

    sitl_seed: int
    current_speed_m_s: float | None = None
    current_dir_deg: float | None = None
    fluid: str | None = None
    aerial_pack_factor: float = 1.0
    aquatic_pack_factor: float = 1.0
    mass_factor: float = 1.0
    faults: tuple[Mapping[str, Any], ...] = field(default=())

    def as_dict(self) -> dict[str, Any]:
        """The flat, JSON-ready values (faults apart: the record keeps them in ``faults``)."""
        return {"sitl_seed": self.sitl_seed, "current_speed_m_s": self.current_speed_m_s,
                "current_dir_deg": self.current_dir_deg, "fluid": self.fluid,
                "aerial_pack_factor": self.aerial_pack_factor,
                "aquatic_pack_factor": self.aquatic_pack_factor,
                "mass_factor": self.mass_factor}

    def current_ned_m_s(self) -> tuple[float, float, float] | None:
        if self.current_speed_m_s is None and self.current_dir_deg is None:
            return None
        speed = self.current_speed_m_s or 0.0
        heading = math.radians(self.current_dir_deg or 0.0)
        return (round(speed * math.cos(heading), 6), round(speed * math.sin(heading), 6), 0.0)


def _rng(campaign_seed: int, trial: int, key: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([campaign_seed, trial,
                                                         KEYS.index(key)]))


def _uniform(spec: VarySpec, key: str, campaign_seed: int, trial: int) -> float | None:
    r = spec.get(key)
    if not isinstance(r, Range):
        return None
    if r.lo == r.hi:
        return r.lo
    return round(float(_rng(campaign_seed, trial, key).uniform(r.lo, r.hi)), _ROUND)


def draw(spec: VarySpec, campaign_seed: int, trial: int, *,
         duration_s: float = 0.0) -> Conditions:
    """Trial ``trial``'s conditions; ``duration_s``: the plan's estimated duration, over
    which the faults (``faults_per_min``) fall."""
    if campaign_seed < 0 or trial < 0:
        raise CampaignUsageError("the campaign seed and the trial index must be >= 0")
    sitl_seed = int(_rng(campaign_seed, trial, "sitl_seed").integers(0, _SITL_SEEDS))
    choice = spec.get("fluid")
    fluid = None
    if isinstance(choice, Choice):
        fluid = choice.options[int(_rng(campaign_seed, trial, "fluid").integers(
            0, len(choice.options)))]

    def factor(key: str) -> float:
        value = _uniform(spec, key, campaign_seed, trial)
        return 1.0 if value is None else value

    return Conditions(
        sitl_seed=sitl_seed,
        current_speed_m_s=_uniform(spec, "current_speed_m_s", campaign_seed, trial),
        current_dir_deg=_uniform(spec, "current_dir_deg", campaign_seed, trial),
        fluid=fluid, aerial_pack_factor=factor("aerial_pack"),
        aquatic_pack_factor=factor("aquatic_pack"), mass_factor=factor("mass"),
        faults=_faults(spec, campaign_seed, trial, duration_s))


def _faults(spec: VarySpec, campaign_seed: int, trial: int,
            duration_s: float) -> tuple[dict[str, Any], ...]:
    rate = _uniform(spec, "faults_per_min", campaign_seed, trial) or 0.0
    if rate <= 0.0 or duration_s <= 0.0:
        return ()
    rng = _rng(campaign_seed, trial, "faults_per_min")
    rng.uniform()  # skip the draw the rate itself took from this stream
    count = int(rng.poisson(rate * duration_s / 60.0))
    lengths = spec.get("fault_s")
    losses = spec.get("fault_loss_db")
    len_lo, len_hi = (lengths.lo, lengths.hi) if isinstance(lengths, Range) else _DEFAULT_FAULT_S
    loss_lo, loss_hi = (losses.lo, losses.hi) if isinstance(losses, Range) else _DEFAULT_LOSS_DB
    faults = []
    for _ in range(count):
        band = _BANDS[int(rng.integers(0, len(_BANDS)))]
        kind = "blackout" if rng.uniform() < 0.5 else "degrade"
        start = round(float(rng.uniform(0.0, duration_s)), 3)
        length = round(float(rng.uniform(len_lo, len_hi)), 3)
        loss = round(float(rng.uniform(loss_lo, loss_hi)), 2)
        fault: dict[str, Any] = {"band": band, "kind": kind, "direction": "both",
                                 "start_s": start, "duration_s": length}
        if kind == "degrade":
            fault["extra_loss_db"] = loss
        faults.append(fault)
    faults.sort(key=lambda f: (f["start_s"], f["band"]))
    return tuple(faults)
