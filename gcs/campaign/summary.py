"""What a campaign's records say: how often the plan succeeds, how it fails, how its figures
spread against the nominal prediction, and which condition most separates failures from
successes.

    summary = summarize(records, nominal_from_plan(plan))
    print("\\n".join(summary.lines()))
    json.dump(summary.as_dict(), f)

Counting. A trial is a success, a failure or an infrastructure error (the trial could not be
run: not a mission result). Infrastructure errors are counted apart and left out of the rate
and of everything below it; the rate is successes over successes and failures, with its 95 %
Wilson score interval (``wilson_interval``), which stays inside [0, 1] and is honest at 0 and
at n successes, where the normal approximation collapses to a width of zero.

Failure reasons. The sequencer's reasons carry numbers ("phase 1 took 250.3 s, more than its
240.0 s"): every number in a reason is shown as ``#`` so that the same failure with other
figures groups into one row (``reason_pattern``); the phase is grouped apart, by index and name.

Distributions (min, p5, median, p95, max, mean; linear-interpolated percentiles) are over the
mission trials (successes and failures) that have the figure; a failed trial's times stop
where it failed, so the low tail of a time distribution with failures is theirs.

Separation. See ``separation``: the ROC AUC of each condition as a predictor of failure.
"""

from __future__ import annotations

import math
import re
import textwrap
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

from gcs.campaign.record import TrialRecord, json_ready

if TYPE_CHECKING:
    from missions.model import Plan
    from missions.predict import Prediction

__all__ = [
    "CampaignSummary",
    "Distribution",
    "Nominal",
    "ReasonCount",
    "Separation",
    "nominal_from_plan",
    "reason_pattern",
    "summarize",
    "wilson_interval",
]

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile
PACKS = ("aerial", "aquatic")
FAULT_COUNT = "fault_count"  # the separation's name for the number of radio faults drawn
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
WIDTH = 80


# -- the interval -----------------------------------------------------------------------------


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion: ``k`` successes in ``n`` trials, ``z`` the
    normal quantile (1.96 for 95 %). (0, 1) when n is 0: nothing is known.

    centre = (p + z²/2n) / (1 + z²/n), half-width = z √(p(1−p)/n + z²/4n²) / (1 + z²/n),
    p = k/n. At k = 0 the lower end is exactly 0 and at k = n the upper end exactly 1 (set so,
    not left to rounding)."""
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


# -- the nominal ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Nominal:
    """The nominal flight ``missions.predict`` gives for a plan: each phase's estimated time
    (s) and the whole flight's, the charge drawn from each pack by the end (mAh) and the margin
    that leaves to the pack's rated capacity (the record's ``energy_margin_mah`` is measured
    the same way), and per band the predicted dark periods (count, total seconds)."""

    plan: str
    phase_names: tuple[str, ...]
    phase_s: tuple[float, ...]
    sim_s: float
    energy_used_mah: Mapping[str, float]
    energy_margin_mah: Mapping[str, float]
    dark_periods: Mapping[str, int]
    dark_s: Mapping[str, float]


def nominal_from_plan(plan: Plan, prediction: Prediction | None = None) -> Nominal:
    """``Nominal`` of a ``missions.Plan`` (``prediction``: its ``missions.predict.predict``,
    if already made). The packs' capacities are the plan's vehicle's (lockstep fits those)."""
    from missions.predict import predict

    pred = prediction if prediction is not None else predict(plan)
    phases = pred.phases
    last = phases[-1] if phases else None
    used = {"aerial": last.aerial_total_mah if last else 0.0,
            "aquatic": last.aquatic_total_mah if last else 0.0}
    vehicle = plan.vehicles[0] if getattr(plan, "vehicles", None) else None
    margin: dict[str, float] = {}
    if vehicle is not None:
        margin = {"aerial": vehicle.aerial_battery_mah - used["aerial"],
                  "aquatic": vehicle.aquatic_battery_mah - used["aquatic"]}
    return Nominal(
        plan=pred.plan,
        phase_names=tuple(p.name for p in phases),
        phase_s=tuple(p.duration_s for p in phases),
        sim_s=max((p.start_time_s + p.duration_s for p in phases), default=0.0),
        energy_used_mah=used,
        energy_margin_mah=margin,
        dark_periods={b: len(pred.dark(b)) for b in pred.bands},
        dark_s={b: sum(d.duration_s for d in pred.dark(b)) for b in pred.bands},
    )


# -- the parts of a summary -------------------------------------------------------------------


@dataclass(frozen=True)
class ReasonCount:
    """Failures whose reasons read the same once their numbers are ``#``: the pattern, how
    many, and the first such reason in full."""

    pattern: str
    count: int
    example: str


@dataclass(frozen=True)
class Distribution:
    """One figure over the mission trials that have it: ``key`` (the record's field, with the
    phase index, pack or band: "sim_s", "phase_sim_s[1]", "energy_margin_mah.aerial",
    "dark_s.2g4"), a label, the unit, the count and the statistics; ``nominal``: the
    prediction's value (None without one)."""

    key: str
    label: str
    unit: str
    n: int
    min: float
    p5: float
    median: float
    p95: float
    max: float
    mean: float
    nominal: float | None
    values: tuple[float, ...] = field(repr=False, default=())


@dataclass(frozen=True)
class Separation:
    """How well one condition tells failures from successes (see ``separation``): ``auc`` the
    ROC AUC of the condition for failure, ``score`` = |auc − 0.5| (0: no information, 0.5:
    perfect), ``kind`` "numeric" or "categorical", ``n`` the trials that have it, and
    ``detail``: which way ("failures have higher values") or the failure rate per value."""

    condition: str
    kind: str
    auc: float
    score: float
    n: int
    detail: str
    # categorical: per value (value, trials, failures); numeric: empty
    per_value: tuple[tuple[str, int, int], ...] = ()


@dataclass(frozen=True)
class CampaignSummary:
    plan: str
    campaign_seeds: tuple[int, ...]
    trials: int  # every record, infrastructure errors included
    successes: int
    failures: int
    infrastructure: int
    rate: float | None  # successes / (successes + failures); None with no mission trial
    interval: tuple[float, float] | None  # its 95 % Wilson interval
    reasons: tuple[ReasonCount, ...]
    phases: tuple[tuple[str, int], ...]  # failures per phase label, most first
    infrastructure_reasons: tuple[ReasonCount, ...]
    distributions: tuple[Distribution, ...]
    separation: tuple[Separation, ...]  # best first; empty when nothing can separate
    separation_note: str | None  # why there is no ranking ("nothing separates: ...")
    nominal: Nominal | None

    @property
    def mission_trials(self) -> int:
        return self.successes + self.failures

    def rate_text(self) -> str:
        """The success rate and its interval, as the table and the report print them."""
        if self.rate is None or self.interval is None:
            return "success rate: no mission trials"
        lo, hi = self.interval
        return (f"success rate {100 * self.rate:.1f} % ({self.successes} of "
                f"{self.mission_trials}), 95 % Wilson interval {100 * lo:.1f} % to "
                f"{100 * hi:.1f} %")

    def counts_text(self) -> str:
        return (f"{self.trials} trials: {self.successes} succeeded, {self.failures} failed; "
                f"infrastructure errors: {self.infrastructure} (not in the rate)")

    def lines(self) -> list[str]:
        """The summary as a plain-text table, at most 80 columns wide."""
        seeds = ", ".join(str(s) for s in self.campaign_seeds)
        out = [f"campaign of plan {self.plan!r} (seed {seeds or '-'})", self.counts_text(),
               self.rate_text()]
        if self.reasons:
            out += ["", _row("failures by reason (numbers as #)", "count")]
            out += [_row("  " + r.pattern, str(r.count)) for r in self.reasons]
            out += ["", _row("failures by phase", "count")]
            out += [_row("  " + label, str(c)) for label, c in self.phases]
        if self.infrastructure_reasons:
            out += ["", _row("infrastructure errors (numbers as #)", "count")]
            out += [_row("  " + r.pattern, str(r.count)) for r in self.infrastructure_reasons]
        if self.distributions:
            out += ["", "distributions over the mission trials (nominal: missions.predict)",
                    _stats_row("", "n", ("min", "p5", "median", "p95", "max", "mean",
                                         "nominal"))]
            for d in self.distributions:
                values = (d.min, d.p5, d.median, d.p95, d.max, d.mean, d.nominal)
                out.append(_stats_row(f"{d.label} {d.unit}", str(d.n),
                                      tuple(_num(v) for v in values)))
        out += ["", "what separates failures from successes (ROC AUC of the condition for "
                    "failure;", "score |AUC - 0.5|: 0 none, 0.5 perfect)"]
        if self.separation_note:
            out.append("  " + self.separation_note)
        else:
            out.append(f"  {'condition':<22}{'score':>6}{'AUC':>6}  which way")
            for s in self.separation:
                # the detail wraps under its own column (36 in) rather than being cut
                detail = textwrap.wrap(s.detail, WIDTH - 36) or [""]
                out.append(_clip(f"  {s.condition:<22}{s.score:>6.2f}{s.auc:>6.2f}  {detail[0]}"))
                out += [" " * 36 + more for more in detail[1:]]
        return out

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (``summary.json``): every field, NaN as null, without the raw values."""
        d = asdict(self)
        for dist in d["distributions"]:
            del dist["values"]
        d["mission_trials"] = self.mission_trials
        d["rate_text"] = self.rate_text()
        ready: dict[str, Any] = json_ready(d)  # a dict stays a dict
        return ready


def _clip(s: str) -> str:
    return s if len(s) <= WIDTH else s[: WIDTH - 3] + "..."


def _row(label: str, value: str) -> str:
    return _clip(f"{_clip(label)[: WIDTH - 8]:<{WIDTH - 8}}{value:>8}")


def _stats_row(label: str, n: str, cells: tuple[str, ...]) -> str:
    # 20 + 4 + 7 × 8 = 80 columns
    label = label if len(label) <= 20 else label[:19] + "~"
    return f"{label:<20}{n:>4}" + "".join(f"{c:>8}" for c in cells)


def _num(v: float | None) -> str:
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:.0f}" if abs(v) >= 10000 else f"{v:.1f}"


# -- counting ---------------------------------------------------------------------------------


def reason_pattern(reason: str | None) -> str:
    """``reason`` with every number as ``#`` (and runs of blanks as one space), so that
    "phase 1 took 250.3 s" and "phase 1 took 251.0 s" read the same: "phase # took # s"."""
    if not reason:
        return "(no reason given)"
    return " ".join(_NUMBER.sub("#", reason).split())


def _reasons(records: Iterable[TrialRecord]) -> tuple[ReasonCount, ...]:
    counts: Counter[str] = Counter()
    example: dict[str, str] = {}
    for r in records:
        p = reason_pattern(r.reason)
        counts[p] += 1
        example.setdefault(p, r.reason or "")
    return tuple(ReasonCount(p, c, example[p])
                 for p, c in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def _phase_label(r: TrialRecord) -> str:
    if r.failed_phase is None:
        return "no phase (before or between phases)"
    return f"{r.failed_phase} {r.failed_phase_name or ''}".rstrip()


# -- distributions ----------------------------------------------------------------------------


def _quantile(sorted_values: Sequence[float], q: float) -> float:
    """Linear interpolation between order statistics (numpy's default, "linear")."""
    pos = q * (len(sorted_values) - 1)
    i = math.floor(pos)
    j = min(i + 1, len(sorted_values) - 1)
    return sorted_values[i] + (pos - i) * (sorted_values[j] - sorted_values[i])


def _distribution(key: str, label: str, unit: str, values: Sequence[float | None],
                  nominal: float | None) -> Distribution | None:
    vs = sorted(v for v in values if v is not None and math.isfinite(v))
    if not vs:
        return None
    return Distribution(key, label, unit, len(vs), vs[0], _quantile(vs, 0.05),
                        _quantile(vs, 0.5), _quantile(vs, 0.95), vs[-1], math.fsum(vs) / len(vs),
                        nominal, tuple(vs))


def _distributions(mission: Sequence[TrialRecord], nominal: Nominal | None
                   ) -> tuple[Distribution, ...]:
    out: list[Distribution | None] = []
    out.append(_distribution("sim_s", "total time", "s", [r.sim_s for r in mission],
                             nominal.sim_s if nominal else None))
    phases = max((len(r.phase_sim_s) for r in mission), default=0)
    for i in range(phases):
        name = ""
        if nominal and i < len(nominal.phase_names):
            name = " " + nominal.phase_names[i]
        vals = [r.phase_sim_s[i] for r in mission if i < len(r.phase_sim_s)]
        nom = nominal.phase_s[i] if nominal and i < len(nominal.phase_s) else None
        out.append(_distribution(f"phase_sim_s[{i}]", f"phase {i}{name}", "s", vals, nom))
    packs = sorted({p for r in mission for p in r.energy_margin_mah},
                   key=lambda p: (PACKS.index(p) if p in PACKS else len(PACKS), p))
    for pack in packs:
        vals = [r.energy_margin_mah[pack] for r in mission if pack in r.energy_margin_mah]
        nom = nominal.energy_margin_mah.get(pack) if nominal else None
        out.append(_distribution(f"energy_margin_mah.{pack}", f"{pack} margin", "mAh", vals,
                                 nom))
    bands = sorted({b for r in mission for b in r.dark_s})
    for band in bands:
        vals = [r.dark_s[band] for r in mission if band in r.dark_s]
        nom = nominal.dark_s.get(band, 0.0) if nominal else None
        out.append(_distribution(f"dark_s.{band}", f"{band} dark", "s", vals, nom))
    return tuple(d for d in out if d is not None)


# -- separation -------------------------------------------------------------------------------


def _auc(fail_values: Sequence[float], ok_values: Sequence[float]) -> float:
    """P(a failure's value > a success's value) + ½ P(equal): the Mann-Whitney form of the
    ROC AUC, by ranks with ties averaged (O(n log n))."""
    tagged = sorted([(v, 1) for v in fail_values] + [(v, 0) for v in ok_values])
    rank_sum = 0.0
    i = 0
    while i < len(tagged):
        j = i
        while j < len(tagged) and tagged[j][0] == tagged[i][0]:
            j += 1
        mid_rank = (i + 1 + j) / 2.0  # the ranks i+1 .. j, averaged
        rank_sum += mid_rank * sum(t for _, t in tagged[i:j])
        i = j
    nf, no = len(fail_values), len(ok_values)
    return (rank_sum - nf * (nf + 1) / 2.0) / (nf * no)


def _condition_values(r: TrialRecord) -> dict[str, Any]:
    values = {k: v for k, v in r.conditions.items() if not k.endswith("seed")}
    values[FAULT_COUNT] = len(r.faults)
    return values


def separation(mission: Sequence[TrialRecord]) -> tuple[tuple[Separation, ...], str | None]:
    """Rank the conditions by how well each tells failures from successes.

    The score of a numeric condition is |AUC − 0.5|, AUC being the area under the ROC curve
    of the condition as a predictor of failure: the probability that a failed trial drew a
    higher value than a successful one (ties half). It is by ranks, so it does not care about
    the condition's unit or scale, nor about outliers, and reads the same for every
    condition: 0.5 (score 0) is no information, 1 or 0 (score 0.5) separates perfectly, above
    0.5 failures come with higher values. It sees monotone effects only: a condition that
    fails at both ends scores low (``current_dir_deg`` is an angle: read its score so).

    A categorical condition (a string, or a bool: "fluid") is given each value's failure rate
    and that rate is the predictor; its AUC is then the best any ordering of its values can
    reach, so with many rare values it flatters; the per-value rates are kept. The number of
    radio faults drawn is a condition (``fault_count``); seeds ("sitl_seed") are not: they are
    names of random streams, not magnitudes.

    With no failures or no successes nothing can be ranked: the note says so."""
    fails = [r for r in mission if r.outcome == "failure"]
    oks = [r for r in mission if r.outcome == "success"]
    if not mission:
        return (), "nothing separates: there are no mission trials"
    if not fails:
        return (), f"nothing separates: all {len(mission)} mission trials succeeded"
    if not oks:
        return (), f"nothing separates: all {len(mission)} mission trials failed"
    per = [(_condition_values(r), r.outcome == "failure") for r in mission]
    names = sorted({k for vals, _ in per for k in vals})
    out: list[Separation] = []
    for name in names:
        pairs = [(vals[name], failed) for vals, failed in per
                 if name in vals and vals[name] is not None]
        if all(_is_number(v) for v, _ in pairs):
            s = _numeric(name, [(float(v), f) for v, f in pairs])
        else:
            s = _categorical(name, [(str(v), f) for v, f in pairs])
        if s is not None:
            out.append(s)
    out.sort(key=lambda s: (-s.score, s.condition))
    return tuple(out), None


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _numeric(name: str, pairs: Sequence[tuple[float, bool]]) -> Separation | None:
    f = [v for v, failed in pairs if failed]
    o = [v for v, failed in pairs if not failed]
    if not f or not o:
        return None
    auc = _auc(f, o)
    if abs(auc - 0.5) < 1e-12:
        detail = "no difference"
    else:
        way = "higher" if auc > 0.5 else "lower"
        detail = f"{way} in failures: median {_g(_median(f))} vs {_g(_median(o))}"
    return Separation(name, "numeric", auc, abs(auc - 0.5), len(pairs), detail)


def _categorical(name: str, pairs: Sequence[tuple[str, bool]]) -> Separation | None:
    trials: Counter[str] = Counter(v for v, _ in pairs)
    failed: Counter[str] = Counter(v for v, f in pairs if f)
    rate = {v: failed[v] / trials[v] for v in trials}
    f = [rate[v] for v, is_f in pairs if is_f]
    o = [rate[v] for v, is_f in pairs if not is_f]
    if not f or not o:
        return None
    auc = _auc(f, o)
    per_value = tuple(sorted(((v, trials[v], failed[v]) for v in trials),
                             key=lambda t: (-t[2] / t[1], t[0])))
    detail = "failed: " + ", ".join(f"{v} {k} of {n}" for v, n, k in per_value)
    return Separation(name, "categorical", auc, abs(auc - 0.5), len(pairs), detail, per_value)


def _median(vs: Sequence[float]) -> float:
    return _quantile(sorted(vs), 0.5)


def _g(v: float) -> str:
    return f"{v:.3g}"


# -- the whole ---------------------------------------------------------------------------------


def summarize(records: Sequence[TrialRecord], nominal: Nominal | None) -> CampaignSummary:
    """The summary of a campaign's ``records`` (any order) against ``nominal`` (None: no
    prediction to compare with)."""
    records = sorted(records, key=lambda r: (r.campaign_seed, r.trial))
    mission = [r for r in records if r.outcome != "infrastructure"]
    fails = [r for r in mission if r.outcome == "failure"]
    infra = [r for r in records if r.outcome == "infrastructure"]
    k, n = len(mission) - len(fails), len(mission)
    phases = Counter(_phase_label(r) for r in fails)
    ranking, note = separation(mission)
    plans = sorted({r.plan for r in records})
    return CampaignSummary(
        plan=", ".join(plans) or (nominal.plan if nominal else ""),
        campaign_seeds=tuple(sorted({r.campaign_seed for r in records})),
        trials=len(records), successes=k, failures=len(fails), infrastructure=len(infra),
        rate=k / n if n else None, interval=wilson_interval(k, n) if n else None,
        reasons=_reasons(fails),
        phases=tuple(sorted(phases.items(), key=lambda kv: (-kv[1], kv[0]))),
        infrastructure_reasons=_reasons(infra),
        distributions=_distributions(mission, nominal),
        separation=ranking, separation_note=note, nominal=nominal)
