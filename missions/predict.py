"""Comms-aware prediction of a plan: which radio links are up along the path, where and when
they go dark, and each phase's time and energy (``amphib-gcs check PLAN``).

``predict(plan)`` walks ``missions.estimate``'s path (the same segments, durations and pack
use; nothing about timing or energy is recomputed here) and samples every leg at least every
``step_m`` metres of path and every ``step_s`` seconds. At each sample it puts the vehicle
where the estimate says it is, finds each band's antenna on it and asks ``link_models`` for
the budget of both directions to each of the plan's ground antennas of that band, in the
plan's water:

- the vehicle's centre of mass is at the estimate's height or depth; at rest at the surface
  (height 0) it floats at its equilibrium draft in the plan's fluid, on land it stands on its
  gear; it is level, and each band's antenna sits at the band's offset on it (the 2.4 GHz one
  8 cm above the centre of mass, the 40 MHz wire in the hull);
- a band's **margin** at a point is the received power over the 1 % PER sensitivity for the
  reference frame, the worse of the two directions, from the best of that band's antennas;
- a band is **up** where, in both directions, at least half the reference frames get through
  (the budget's packet error rate and the band's burst losses: ``BandChannel.is_up`` with no
  faults), and **dark** elsewhere. A band with no ground antenna is dark everywhere (its
  margin is None).

A segment's duration is spread evenly along it (the estimate gives a segment's time, not its
speed profile). Where the state changes between two samples the change is found by bisection
along the segment, so the dark periods' start and length do not depend on the sampling step. A dark
period shorter than the step between two samples that are both up can be missed.

Pure: no I/O except ``check_main``, the command-line edge, which reads the file, prints and
returns the exit status.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

from link_models.bands import BANDS
from link_models.bands import band as get_band
from link_models.budget import (
    DIRECTIONS,
    GroundAntenna,
    LinkGeometry,
    antenna_position_ned,
    link_budget,
    path_loss,
)
from link_models.media import medium as get_medium
from link_models.rf import Dielectric
from missions import performance
from missions.errors import Issue, PlanError, format_path
from missions.estimate import Leg, PlanEstimate, Point, Segment, State, estimate
from missions.fence import FenceApproach, approach, summary_lines
from missions.geometry import WorldView, build_world
from missions.model import Domain, Plan, resolve
from missions.vehicles import VehicleOptions

__all__ = [
    "DEFAULT_STEP_M",
    "DEFAULT_STEP_S",
    "BandLeg",
    "DarkPeriod",
    "LegPrediction",
    "LinkSample",
    "PhasePrediction",
    "Prediction",
    "check_main",
    "format_table",
    "predict",
]

DEFAULT_STEP_M = 1.0  # a sample at least every metre of path ...
DEFAULT_STEP_S = 0.5  # ... and every half second
UP_DELIVERY = 0.5  # a direction is up while at least half the reference frames get through
_BISECT_ITERATIONS = 14  # a change of state located to 1/16384 of the samples' interval
_LEVEL = (1.0, 0.0, 0.0, 0.0)  # level attitude, wxyz


# -- results ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinkSample:
    """The links at one point of the path: ``time_s`` from the vehicle's plan start, where
    (``point``: north, east, up m; up negative under water), and per band (in
    ``Prediction.bands`` order) the margin in dB (None: no ground antenna) and whether it is
    up."""

    time_s: float
    point: Point
    margin_db: tuple[float | None, ...]
    up: tuple[bool, ...]


@dataclass(frozen=True)
class BandLeg:
    """One band over one leg: the least and greatest margin sampled (dB; None without a
    ground antenna) and how long the band is up and dark during the leg (s)."""

    band: str
    min_margin_db: float | None
    max_margin_db: float | None
    up_s: float
    dark_s: float
    up_at_start: bool
    up_at_end: bool

    @property
    def state(self) -> str:
        """"up" throughout, "dark" throughout, or "partly" dark."""
        if self.dark_s <= 0.0 and self.up_at_start and self.up_at_end:
            return "up"
        if self.up_s <= 0.0 and not self.up_at_start and not self.up_at_end:
            return "dark"
        return "partly"


@dataclass(frozen=True)
class LegPrediction:
    """One item of a phase (``phase``, ``item``: the plan's indices): its time from the
    vehicle's plan start and duration (the estimate's), where it starts and ends, each band's
    summary and the samples."""

    phase: int
    item: int
    kind: str
    vehicle: str
    start_time_s: float
    duration_s: float
    start: Point
    end: Point
    bands: tuple[BandLeg, ...]
    samples: tuple[LinkSample, ...]


@dataclass(frozen=True)
class DarkPeriod:
    """A stretch of time during which one band is dark for one vehicle: when (``start_time_s``
    from the vehicle's plan start, ``duration_s``), where it starts and ends (phase and item
    indices, positions) and the worst margin sampled in it (dB; None without an antenna).
    ``to_end``: still dark when the plan ends."""

    band: str
    vehicle: str
    start_time_s: float
    duration_s: float
    phase: int
    item: int
    kind: str
    start: Point
    end_phase: int
    end_item: int
    end: Point
    worst_margin_db: float | None
    to_end: bool

    @property
    def end_time_s(self) -> float:
        return self.start_time_s + self.duration_s

    @property
    def where(self) -> str:
        """``phases[1].items[0]`` of its start."""
        return format_path(("phases", self.phase, "items", self.item))


@dataclass(frozen=True)
class PhasePrediction:
    """One phase: the estimate's time and this phase's own charge drawn from each pack (mAh;
    ``aerial_total_mah`` / ``aquatic_total_mah``: the vehicle's running totals by its end,
    against ``aerial_usable_mah`` / ``aquatic_usable_mah``), its legs, and the dark periods
    that start in it."""

    index: int
    name: str
    medium: Domain
    vehicle: str
    start_time_s: float
    duration_s: float
    aerial_mah: float
    aquatic_mah: float
    aerial_total_mah: float
    aquatic_total_mah: float
    aerial_usable_mah: float
    aquatic_usable_mah: float
    before: State
    after: State
    legs: tuple[LegPrediction, ...]
    dark: tuple[DarkPeriod, ...]

    def dark_s(self, band: str) -> float:
        """Seconds of this phase during which ``band`` is dark."""
        return sum(b.dark_s for leg in self.legs for b in leg.bands if b.band == band)


@dataclass(frozen=True)
class AntennaSpot:
    """A ground antenna the prediction used: name, band, north and east of home, height."""

    name: str
    band: str
    north_m: float
    east_m: float
    height_m: float


@dataclass(frozen=True)
class Prediction:
    """The whole plan: its name, water, the bands (the order of every per-band tuple), the
    ground antennas, the sampling steps, the phases in plan order and every dark period; and
    the fence's closest approach along the path, with the fence and rally summary."""

    plan: str
    fluid: str
    bands: tuple[str, ...]
    antennas: tuple[AntennaSpot, ...]
    step_m: float
    step_s: float
    phases: tuple[PhasePrediction, ...]
    dark_periods: tuple[DarkPeriod, ...]
    warnings: tuple[str, ...] = field(default=())
    fence: FenceApproach | None = None  # how close the path comes to the plan's fence
    fence_lines: tuple[str, ...] = ()  # the fence and rally summary (fence.summary_lines)

    @property
    def legs(self) -> tuple[LegPrediction, ...]:
        return tuple(leg for p in self.phases for leg in p.legs)

    def dark(self, band: str) -> tuple[DarkPeriod, ...]:
        """The dark periods of ``band``, in time order per vehicle."""
        return tuple(d for d in self.dark_periods if d.band == band)

    def to_json(self, samples: bool = True) -> dict[str, Any]:
        """A JSON-ready dict (``json.dumps`` takes it as is); ``samples=False`` leaves the
        per-sample lists out."""
        return {
            "plan": self.plan,
            "fluid": self.fluid,
            "bands": list(self.bands),
            "antennas": [_antenna_json(a) for a in self.antennas],
            "sampling": {"step_m": self.step_m, "step_s": self.step_s},
            "up_rule": f"both directions deliver at least {UP_DELIVERY:.0%} of reference frames",
            "phases": [_phase_json(p, self.bands, samples) for p in self.phases],
            "dark_periods": [_dark_json(d) for d in self.dark_periods],
            "fence": _fence_json(self.fence),
            "fence_summary": list(self.fence_lines),
            "warnings": list(self.warnings),
        }


# -- the radio side ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Radio:
    """One band's ground antennas and the water, for budgets at a vehicle position."""

    band: str
    ground: tuple[GroundAntenna, ...]
    water: Dielectric
    offset_body_m: tuple[float, float, float]
    ge_delivery: float  # 1 − the burst chain's long-run loss

    def evaluate(self, com_ned: tuple[float, float, float]) -> tuple[float | None, bool]:
        """(margin dB, up) with the vehicle's centre of mass at ``com_ned``, level."""
        if not self.ground:
            return None, False
        geom = LinkGeometry(antenna_position_ned(com_ned, _LEVEL, self.offset_body_m))
        best: float | None = None
        up = False
        for g in self.ground:
            p = path_loss(self.band, geom, self.water, g)
            worst_margin = math.inf
            worst_delivery = 1.0
            for d in DIRECTIONS:
                b = link_budget(self.band, geom, self.water, d, g, path=p)
                worst_margin = min(worst_margin, b.margin_db)
                worst_delivery = min(worst_delivery, (1.0 - b.per) * self.ge_delivery)
            best = worst_margin if best is None else max(best, worst_margin)
            up = up or worst_delivery >= UP_DELIVERY
        return best, up


def _rest_depths(fluid: str) -> tuple[float, float]:
    """(centre of mass depth floating in ``fluid``, centre of mass height standing on level
    ground at water level), metres; a liquid too light to float in: awash (depth 0)."""
    p = performance.current()
    return p.fluid(fluid).rest_depth_m, p.gear_height_m


class _Path:
    """Estimate points to the vehicle's centre of mass (NED) and the links there."""

    def __init__(self, plan: Plan, view: WorldView, radios: Sequence[_Radio]) -> None:
        self.view = view
        self.radios = radios
        self.float_depth, self.gear_height = _rest_depths(plan.world.fluid)

    def com(self, p: Point) -> tuple[float, float, float]:
        if p.up_m != 0.0:
            return (p.north_m, p.east_m, -p.up_m)
        if self.view.over_water(p.north_m, p.east_m):
            return (p.north_m, p.east_m, self.float_depth)
        ground = -self.view.bed_depth_m(p.north_m, p.east_m)  # the land's height
        return (p.north_m, p.east_m, -(max(ground, 0.0) + self.gear_height))

    def at(self, seg: Segment, u: float) -> tuple[Point, tuple[float, float, float]]:
        """The point a fraction ``u`` along ``seg`` and the centre of mass there (the rest
        positions of the ends interpolated, so a takeoff starts from the gear or the draft)."""
        a, b = seg.start, seg.end
        pa, pb = self.com(a), self.com(b)
        pt = Point(a.north_m + u * (b.north_m - a.north_m), a.east_m + u * (b.east_m - a.east_m),
                   a.up_m + u * (b.up_m - a.up_m))
        c = (pa[0] + u * (pb[0] - pa[0]), pa[1] + u * (pb[1] - pa[1]),
             pa[2] + u * (pb[2] - pa[2]))
        return pt, c

    def links(self, com: tuple[float, float, float]) -> tuple[tuple[float | None, ...],
                                                              tuple[bool, ...]]:
        results = [r.evaluate(com) for r in self.radios]
        return tuple(m for m, _ in results), tuple(u for _, u in results)


# -- the walk ---------------------------------------------------------------------------------


@dataclass
class _Span:
    """A stretch of one band's timeline with one state (for merging into dark periods)."""

    t0: float
    t1: float
    up: bool
    phase: int
    item: int
    kind: str
    p0: Point
    p1: Point
    worst: float | None


def _min_opt(a: float | None, b: float | None) -> float | None:
    if a is None:
        return b
    if b is None:
        return a
    return min(a, b)


def _bisect(f: Callable[[float], bool], lo: float, hi: float, state_lo: bool) -> float:
    """The fraction in (lo, hi) where ``f`` changes from ``state_lo``."""
    for _ in range(_BISECT_ITERATIONS):
        mid = 0.5 * (lo + hi)
        if f(mid) == state_lo:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _leg(path: _Path, leg: Leg, bands: tuple[str, ...], step_m: float, step_s: float,
         spans: list[list[_Span]]) -> LegPrediction:
    nb = len(bands)
    samples: list[LinkSample] = []
    up_s = [0.0] * nb
    dark_s = [0.0] * nb
    t = leg.start_time_s
    segments = leg.segments or (Segment(leg.start, leg.end, 0.0, leg.before is State.AIR),)
    for seg in segments:
        length = math.dist(seg.start, seg.end)
        count = max(1, math.ceil(length / step_m - 1e-9), math.ceil(seg.duration_s / step_s
                                                                     - 1e-9))
        if seg.duration_s <= 0.0 and length <= 0.0:
            count = 1
        us = [k / count for k in range(count + 1)]
        evals = []
        for u in us:
            pt, c = path.at(seg, u)
            margins, ups = path.links(c)
            evals.append((u, pt, margins, ups))
            ts = t + u * seg.duration_s
            if not samples or abs(samples[-1].time_s - ts) > 1e-9 or samples[-1].point != pt:
                samples.append(LinkSample(ts, pt, margins, ups))
        for k in range(count):
            u0, _, m0, s0 = evals[k]
            u1, _, m1, s1 = evals[k + 1]
            for i in range(nb):
                worst = _min_opt(m0[i], m1[i])
                cuts: list[tuple[float, bool]] = [(u0, s0[i])]
                if s0[i] != s1[i]:

                    def state(u: float, _i: int = i, _seg: Segment = seg) -> bool:
                        return path.links(path.at(_seg, u)[1])[1][_i]

                    cuts.append((_bisect(state, u0, u1, s0[i]), s1[i]))
                cuts.append((u1, s1[i]))
                for (ua, st), (ub, _) in pairwise(cuts):
                    dt = (ub - ua) * seg.duration_s
                    if st:
                        up_s[i] += dt
                    else:
                        dark_s[i] += dt
                    pa, pb = path.at(seg, ua)[0], path.at(seg, ub)[0]
                    _append(spans[i], _Span(t + ua * seg.duration_s, t + ub * seg.duration_s,
                                            st, leg.phase, leg.item, leg.kind, pa, pb, worst))
        t += seg.duration_s
    band_legs = []
    for i, name in enumerate(bands):
        known = [m for m in (s.margin_db[i] for s in samples) if m is not None]
        band_legs.append(BandLeg(
            name, min(known) if known else None, max(known) if known else None,
            up_s[i], dark_s[i], samples[0].up[i], samples[-1].up[i]))
    return LegPrediction(leg.phase, leg.item, leg.kind, leg.vehicle, leg.start_time_s,
                         leg.duration_s, leg.start, leg.end, tuple(band_legs), tuple(samples))


def _append(spans: list[_Span], s: _Span) -> None:
    """Extend the last span if it has the same state and touches, else start a new one."""
    if spans and spans[-1].up == s.up and abs(spans[-1].t1 - s.t0) < 1e-9:
        last = spans[-1]
        last.t1, last.p1 = s.t1, s.p1
        last.worst = _min_opt(last.worst, s.worst)
        return
    if s.t1 - s.t0 <= 0.0 and spans:
        return  # an instant (a speed item, a phase's start): nothing to time
    spans.append(s)


def _dark_periods(band: str, vehicle: str, spans: list[_Span],
                  ends: list[tuple[float, int, int]]) -> list[DarkPeriod]:
    out = []
    last_t = max((s.t1 for s in spans), default=0.0)
    for s in spans:
        if s.up or s.t1 - s.t0 <= 0.0:
            continue
        end_phase, end_item = s.phase, s.item
        for t_end, ph, it in ends:  # the leg in which it ends
            if t_end >= s.t1 - 1e-9:
                end_phase, end_item = ph, it
                break
        out.append(DarkPeriod(band, vehicle, s.t0, s.t1 - s.t0, s.phase, s.item, s.kind, s.p0,
                              end_phase, end_item, s.p1, s.worst, s.t1 >= last_t - 1e-9))
    return out


def _radios(plan: Plan, bands: tuple[str, ...]) -> tuple[tuple[_Radio, ...],
                                                           tuple[AntennaSpot, ...]]:
    water = get_medium(plan.world.fluid)
    spots = []
    radios = []
    for name in bands:
        b = get_band(name)
        grounds = []
        for a in plan.effective_antennas():
            if a.band.value != name:
                continue
            n, e = (0.0, 0.0) if a.position is None else resolve(plan.home, a.position)
            grounds.append(GroundAntenna(n, e, a.height_m))
            spots.append(AntennaSpot(a.name, name, n, e, a.height_m))
        radios.append(_Radio(name, tuple(grounds), water, b.antenna_offset_body_m,
                             1.0 - b.bursts.loss_rate))
    return tuple(radios), tuple(spots)


def predict(plan: Plan, *, step_m: float = DEFAULT_STEP_M, step_s: float = DEFAULT_STEP_S,
            est: PlanEstimate | None = None, warnings: Sequence[str] = ()) -> Prediction:
    """The links along ``plan`` (see the module docstring), on ``missions.estimate``'s path
    and timings (``est``, if already computed). ``warnings``: carried into the result (the
    plan's check warnings, for the command line)."""
    if not (step_m > 0.0 and step_s > 0.0 and math.isfinite(step_m) and math.isfinite(step_s)):
        raise ValueError("the sampling steps must be finite and > 0")
    view = WorldView(build_world(plan))
    est = est or estimate(plan, view)
    bands = tuple(BANDS)
    radios, spots = _radios(plan, bands)
    path = _Path(plan, view, radios)
    spans: dict[str, list[list[_Span]]] = {}
    ends: dict[str, list[tuple[float, int, int]]] = {}
    phases = []
    for pe in est.phases:
        vspans = spans.setdefault(pe.vehicle, [[] for _ in bands])
        vends = ends.setdefault(pe.vehicle, [])
        legs = []
        for leg in pe.legs:
            legs.append(_leg(path, leg, bands, step_m, step_s, vspans))
            vends.append((leg.start_time_s + leg.duration_s, leg.phase, leg.item))
        phases.append((pe, tuple(legs)))
    dark: list[DarkPeriod] = []
    for vehicle, per_band in spans.items():
        for i, name in enumerate(bands):
            dark += _dark_periods(name, vehicle, per_band[i], ends[vehicle])
    out = []
    for pe, predicted in phases:
        own_air = sum(leg.aerial_mah for leg in pe.legs)
        own_aqua = sum(leg.aquatic_mah for leg in pe.legs)
        mine = tuple(d for d in dark if d.phase == pe.index and d.vehicle == pe.vehicle)
        out.append(PhasePrediction(
            pe.index, pe.name, pe.medium, pe.vehicle, pe.start_time_s, pe.duration_s, own_air,
            own_aqua, pe.aerial.used_mah, pe.aquatic.used_mah, pe.aerial.usable_mah,
            pe.aquatic.usable_mah, pe.before, pe.after, predicted, mine))
    near = approach(plan, est)
    return Prediction(plan.metadata.name, plan.world.fluid, bands, spots, step_m, step_s,
                      tuple(out), tuple(dark), tuple(warnings), near,
                      tuple(summary_lines(plan, est, near)))


# -- JSON -------------------------------------------------------------------------------------


def _r(x: float | None, nd: int = 3) -> float | None:
    return None if x is None else round(x, nd)


def _point(p: Point) -> dict[str, float | None]:
    return {"north_m": _r(p.north_m), "east_m": _r(p.east_m), "up_m": _r(p.up_m)}


def _antenna_json(a: AntennaSpot) -> dict[str, Any]:
    return {"name": a.name, "band": a.band, "north_m": _r(a.north_m), "east_m": _r(a.east_m),
            "height_m": a.height_m}


def _dark_json(d: DarkPeriod) -> dict[str, Any]:
    return {"band": d.band, "vehicle": d.vehicle, "start_time_s": _r(d.start_time_s),
            "duration_s": _r(d.duration_s), "end_time_s": _r(d.end_time_s),
            "phase": d.phase, "item": d.item, "kind": d.kind, "where": d.where,
            "start": _point(d.start), "end_phase": d.end_phase, "end_item": d.end_item,
            "end": _point(d.end), "worst_margin_db": _r(d.worst_margin_db, 2),
            "to_end": d.to_end}


def _fence_json(f: FenceApproach | None) -> dict[str, Any] | None:
    if f is None:
        return None
    return {"clearance_m": _r(f.clearance_m), "north_m": _r(f.north_m), "east_m": _r(f.east_m),
            "phase": f.phase, "item": f.item, "zone": f.zone or None,
            "highest_m": _r(f.highest_m), "deepest_m": _r(f.deepest_m)}


def _leg_json(leg: LegPrediction, bands: tuple[str, ...], samples: bool) -> dict[str, Any]:
    out: dict[str, Any] = {
        "item": leg.item, "kind": leg.kind, "start_time_s": _r(leg.start_time_s),
        "duration_s": _r(leg.duration_s), "start": _point(leg.start), "end": _point(leg.end),
        "bands": {b.band: {"state": b.state, "min_margin_db": _r(b.min_margin_db, 2),
                           "max_margin_db": _r(b.max_margin_db, 2), "up_s": _r(b.up_s),
                           "dark_s": _r(b.dark_s)} for b in leg.bands},
    }
    if samples:
        out["samples"] = [
            {"time_s": _r(s.time_s), **_point(s.point),
             "margin_db": {name: _r(m, 2) for name, m in zip(bands, s.margin_db, strict=True)},
             "up": dict(zip(bands, s.up, strict=True))} for s in leg.samples]
    return out


def _phase_json(p: PhasePrediction, bands: tuple[str, ...], samples: bool) -> dict[str, Any]:
    return {
        "index": p.index, "name": p.name, "medium": p.medium.value, "vehicle": p.vehicle,
        "start_time_s": _r(p.start_time_s), "duration_s": _r(p.duration_s),
        "before": p.before.value, "after": p.after.value,
        "energy_mah": {"aerial": _r(p.aerial_mah, 2), "aquatic": _r(p.aquatic_mah, 2)},
        "energy_total_mah": {"aerial": _r(p.aerial_total_mah, 2),
                             "aquatic": _r(p.aquatic_total_mah, 2)},
        "usable_mah": {"aerial": _r(p.aerial_usable_mah, 1),
                       "aquatic": _r(p.aquatic_usable_mah, 1)},
        "dark_s": {b: _r(p.dark_s(b)) for b in bands},
        "legs": [_leg_json(leg, bands, samples) for leg in p.legs],
        "dark": [_dark_json(d) for d in p.dark],
    }


# -- the text table ---------------------------------------------------------------------------


def _margins(b: BandLeg) -> str:
    if b.min_margin_db is None or b.max_margin_db is None:
        return "no antenna"
    lo, hi = b.min_margin_db, b.max_margin_db

    def db(x: float) -> str:
        return "<-999" if x < -999 else f"{x:+.0f}"

    span = db(lo) if round(lo) == round(hi) else f"{db(lo)}..{db(hi)}"
    if b.state == "up":
        return f"up   {span}"
    if b.state == "dark":
        return f"DARK {span}"
    return f"dark {b.dark_s:.1f} s {span}"


def _where(p: Point) -> str:
    v = f"{p.up_m:.1f} m up" if p.up_m >= 0 else f"{-p.up_m:.1f} m deep"
    return f"N {p.north_m:.1f} E {p.east_m:.1f}, {v}"


def _time(s: float) -> str:
    return f"{s:.1f} s" if s < 120 else f"{s / 60:.1f} min"


def format_table(pred: Prediction, *, with_warnings: bool = True) -> str:
    """The prediction as text: one row per phase and per leg (time, duration, each band's
    state and margin range in dB, pack use), then the dark periods (and the warnings)."""
    names = [f"{b} margin dB" for b in pred.bands]
    width = 24
    head = (f"{'phase / item':<28}{'start s':>8}{'time s':>8}  "
            + "".join(f"{n:<{width}}" for n in names) + f"{'aerial mAh':>11}{'aquatic mAh':>12}")
    ants = "; ".join(f"{a.band} {a.name!r} at N {a.north_m:.1f} E {a.east_m:.1f}, "
                     f"{a.height_m:g} m up" for a in pred.antennas) or "none"
    lines = [f"plan {pred.plan!r}: {pred.fluid} water; ground antennas: {ants}",
             f"margins: received power over the 1 % PER sensitivity, the worse direction; "
             f"'up': both directions deliver at least {UP_DELIVERY:.0%} of frames; sampled "
             f"every {pred.step_m:g} m and {pred.step_s:g} s", "", head,
             "-" * len(head)]
    for p in pred.phases:
        title = f"{p.index} {p.name} ({p.medium.value})"
        dark = ", ".join(f"{b} dark {p.dark_s(b):.1f} s" for b in pred.bands if p.dark_s(b) > 0)
        lines.append(f"{title:<28}{p.start_time_s:>8.1f}{p.duration_s:>8.1f}  "
                     + f"{dark:<{width * len(pred.bands)}}"
                     + f"{p.aerial_mah:>11.1f}{p.aquatic_mah:>12.1f}")
        for leg in p.legs:
            label = f"  [{leg.item}] {leg.kind}"
            lines.append(f"{label:<28}{leg.start_time_s:>8.1f}{leg.duration_s:>8.1f}  "
                         + "".join(f"{_margins(b):<{width}}" for b in leg.bands).rstrip())
    lines.append("")
    if not pred.dark_periods:
        lines.append("dark periods: none")
    else:
        lines.append("dark periods:")
        vehicles = {p.vehicle for p in pred.phases}
        for d in pred.dark_periods:
            who = f" {d.vehicle}" if len(vehicles) > 1 else ""
            until = ("to the end of the plan" if d.to_end else
                     f"until phases[{d.end_phase}].items[{d.end_item}] at {_where(d.end)}")
            worst = ("" if d.worst_margin_db is None
                     else ", worst margin below -999 dB" if d.worst_margin_db < -999
                     else f", worst margin {d.worst_margin_db:+.0f} dB")
            lines.append(f"  {d.band}{who}: dark at {d.start_time_s:.1f} s for "
                         f"{_time(d.duration_s)}, from {d.where} {d.kind} at {_where(d.start)} "
                         f"{until}{worst}")
    if pred.fence_lines:
        lines.append("")
        lines.extend(pred.fence_lines)
    for w in pred.warnings if with_warnings else ():
        lines.append(f"warning: {w}")
    return "\n".join(lines)


# -- the command-line edge --------------------------------------------------------------------


def check_main(path: str, as_json: bool = False, vehicle: VehicleOptions | None = None) -> int:
    """``amphib-gcs check PLAN [--json]``: load and check the plan in ``path`` (any format
    ``missions.load`` reads), predict its links and print the table (or the JSON) on stdout;
    exit status 0. A file that cannot be read or a plan that is not valid prints one line per
    problem on stderr (``FILE:LINE: WHERE: what is wrong and why``) and returns 2; the plan's
    warnings go to stderr with the table, or into the JSON. ``vehicle``: the packs a command
    line states (``missions.vehicles.vehicle_options``: --aerial-mah, --aquatic-mah,
    --vehicle)."""
    from missions.files import validate

    try:
        report = validate(path, vehicle=vehicle)
    except PlanError as exc:
        for issue in exc.issues:
            print(issue, file=sys.stderr)
        return 2
    warnings = tuple(str(w.located(path, w.line)) for w in report.warnings)
    try:
        pred = predict(report.plan, est=report.estimate, warnings=warnings)
    except ValueError as exc:  # a plan check passed but the link model refused
        print(Issue(f"cannot predict the links: {exc}", source=path), file=sys.stderr)
        return 2
    if as_json:
        print(json.dumps(pred.to_json(), indent=2))
    else:
        for w in warnings:
            print(w, file=sys.stderr)
        print(format_table(pred, with_warnings=False))
    return 0
