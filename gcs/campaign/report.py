"""A campaign's ``report.html``: one self-contained page with the summary's numbers and its
plots.

Self-contained: the styles are in the page, each plot is a PNG in a ``data:`` URI, there is
no script and no link, image, font or style sheet from anywhere else, so the page reads the
same offline, from a mail attachment or an archive, and fetches nothing. Plots are drawn with
matplotlib's object API (``matplotlib.figure.Figure``, no pyplot: no global state, no GUI
backend), the ``plot`` extra. Without it the page is the same but for the plots, each
replaced by a line saying so (``PLOTS_MISSING``): the numbers never depend on matplotlib.

The plots: histograms of the total time, of each pack's energy margin and of each band's dark
time, successes and failures stacked, with the nominal prediction as a dashed line; and the
outcome against the condition that most separates failures from successes.
"""

from __future__ import annotations

import base64
import functools
import html
import io
import math
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gcs.campaign.record import TrialRecord
from gcs.campaign.summary import CampaignSummary, Distribution, Separation

__all__ = ["PLOTS_MISSING", "plots_available", "render_report", "write_report"]

PLOTS_MISSING = ("the plots are left out: they need matplotlib, the plot extra "
                 "(pip install -e '.[plot]')")

OK_COLOUR = "#2a7ab0"  # successes
FAIL_COLOUR = "#d0452f"  # failures
NOMINAL_COLOUR = "#222222"
_DPI = 100
_STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; max-width: 60rem; margin: 1.5rem auto;
       padding: 0 1rem; color: #1b1b1b; background: #fff; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.15rem; margin-top: 2rem; }
.rate { font-size: 1.2rem; font-weight: 600; }
table { border-collapse: collapse; margin: .5rem 0; }
th, td { padding: .2rem .6rem; border-bottom: 1px solid #ddd; text-align: left; }
td.n { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1rem 0; } figcaption { color: #444; font-size: .9rem; }
img { max-width: 100%; height: auto; display: block; }
.note { color: #444; }
"""


def plots_available() -> bool:
    """Whether matplotlib (the ``plot`` extra) can be imported here."""
    try:
        import matplotlib.figure  # noqa: F401
    except ImportError:
        return False
    return True


def write_report(summary: CampaignSummary, records: Sequence[TrialRecord],
                 path: Path | str) -> Path:
    """Write ``render_report(summary, records)`` to ``path`` (UTF-8); the path."""
    path = Path(path)
    path.write_text(render_report(summary, records), encoding="utf-8")
    return path


def render_report(summary: CampaignSummary, records: Sequence[TrialRecord]) -> str:
    """The page, as a string."""
    e = html.escape
    mission = [r for r in records if r.outcome != "infrastructure"]
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>Campaign of {e(summary.plan)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>Campaign of plan {e(summary.plan)}</h1>",
        f'<p class="rate" id="rate">{e(summary.rate_text())}</p>',
        f'<p id="counts">{e(summary.counts_text())}; campaign seed '
        f'{e(", ".join(map(str, summary.campaign_seeds)) or "-")}.</p>',
    ]
    parts += _failure_tables(summary)
    parts += _distribution_section(summary, mission)
    parts += _separation_section(summary, mission)
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


# -- tables -----------------------------------------------------------------------------------


def _table(head: Sequence[str], rows: Sequence[Sequence[Any]], numeric: set[int],
           table_id: str) -> str:
    e = html.escape
    out = [f'<table id="{table_id}"><thead><tr>'
           + "".join(f"<th>{e(h)}</th>" for h in head) + "</tr></thead><tbody>"]
    for row in rows:
        out.append("<tr>" + "".join(
            f'<td class="n">{e(str(c))}</td>' if i in numeric else f"<td>{e(str(c))}</td>"
            for i, c in enumerate(row)) + "</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _failure_tables(s: CampaignSummary) -> list[str]:
    out = ["<h2>Failures</h2>"]
    if not s.reasons:
        out.append('<p class="note">No failures.</p>')
    else:
        out.append('<p class="note">Reasons with their numbers shown as #, so that one failure '
                   "with different figures is one row; an example in full.</p>")
        out.append(_table(("reason", "failures", "example"),
                          [(r.pattern, r.count, r.example) for r in s.reasons], {1},
                          "reasons"))
        out.append(_table(("failed phase", "failures"), s.phases, {1}, "phases"))
    if s.infrastructure_reasons:
        out.append("<p>Infrastructure errors (the trial could not be run; not in the rate):</p>")
        out.append(_table(("error", "trials", "example"),
                          [(r.pattern, r.count, r.example) for r in s.infrastructure_reasons],
                          {1}, "infrastructure"))
    return out


def _distribution_section(s: CampaignSummary, mission: Sequence[TrialRecord]) -> list[str]:
    out = ["<h2>Distributions</h2>"]
    if not s.distributions:
        return [*out, '<p class="note">No figures recorded.</p>']
    out.append('<p class="note">Over the mission trials; the nominal is missions.predict\'s '
               "prediction for the plan. A failed trial's times stop where it failed.</p>")

    def f(v: float | None) -> str:
        return "-" if v is None else f"{v:.1f}"

    rows = [(f"{d.label} ({d.unit})", d.n, f(d.min), f(d.p5), f(d.median), f(d.p95), f(d.max),
             f(d.mean), f(d.nominal)) for d in s.distributions]
    out.append(_table(("figure", "n", "min", "p5", "median", "p95", "max", "mean", "nominal"),
                      rows, set(range(1, 9)), "distributions"))
    groups = [("plot-time", "Total simulated time",
               [d for d in s.distributions if d.key == "sim_s"]),
              ("plot-energy", "Energy margin left to each pack's capacity",
               [d for d in s.distributions if d.key.startswith("energy_margin_mah.")]),
              ("plot-dark", "Dark time per band",
               [d for d in s.distributions if d.key.startswith("dark_s.")])]
    for plot_id, title, dists in groups:
        if dists:
            out.append(_figure(plot_id, functools.partial(_histograms, dists, mission), title
                               + ": successes and failures stacked, the nominal dashed."))
    return out


def _separation_section(s: CampaignSummary, mission: Sequence[TrialRecord]) -> list[str]:
    out = ["<h2>What separates failures from successes</h2>"]
    if s.separation_note:
        return [*out, f'<p class="note" id="separation-note">{html.escape(s.separation_note)}'
                      "</p>"]
    out.append('<p class="note">Score: |AUC &minus; 0.5|, the AUC being the area under the ROC '
               "curve of the condition as a predictor of failure (0.5: no information, 0 or 1: "
               "perfect); a categorical condition is scored by its values' failure rates.</p>")
    out.append(_table(("condition", "score", "AUC", "which way"),
                      [(x.condition, f"{x.score:.2f}", f"{x.auc:.2f}", x.detail)
                       for x in s.separation], {1, 2}, "separation"))
    best = s.separation[0]
    out.append(_figure("plot-separation", lambda: _outcome_against(best, mission),
                       f"Outcome against {best.condition}, the most separating condition."))
    return out


def _figure(plot_id: str, draw: Callable[[], bytes], caption: str) -> str:
    """The plot ``draw`` makes, inline; without matplotlib a note in its place."""
    if not plots_available():
        return (f'<p class="note" id="{plot_id}">{html.escape(caption)} ({PLOTS_MISSING}.)'
                "</p>")
    png = draw()
    w, h = _png_size(png)
    data = base64.b64encode(png).decode("ascii")
    return (f'<figure id="{plot_id}"><img src="data:image/png;base64,{data}" width="{w}" '
            f'height="{h}" alt="{html.escape(caption)}"><figcaption>{html.escape(caption)}'
            "</figcaption></figure>")


def _png_size(png: bytes) -> tuple[int, int]:
    # the IHDR chunk: width and height, big-endian, at bytes 16..24
    return int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")


# -- plots ------------------------------------------------------------------------------------


def _new_figure(panels: int) -> tuple[Any, list[Any]]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(min(4.2 * panels, 9.0), 3.0), dpi=_DPI, layout="constrained")
    axes = fig.subplots(1, panels, squeeze=False)[0]
    return fig, list(axes)


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    # no Software stamp: the page is the same bytes from the same records
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def _values(d: Distribution, mission: Sequence[TrialRecord], outcome: str) -> list[float]:
    out = []
    for r in mission:
        if r.outcome != outcome:
            continue
        v = _figure_of(r, d.key)
        if v is not None:
            out.append(v)
    return out


def _figure_of(r: TrialRecord, key: str) -> float | None:
    if key == "sim_s":
        return r.sim_s
    if key.startswith("phase_sim_s["):
        i = int(key[len("phase_sim_s["):-1])
        return r.phase_sim_s[i] if i < len(r.phase_sim_s) else None
    field_name, _, sub = key.partition(".")
    value = getattr(r, field_name, {}).get(sub)
    return None if value is None else float(value)


def _histograms(dists: Sequence[Distribution], mission: Sequence[TrialRecord]) -> bytes:
    fig, axes = _new_figure(len(dists))
    for ax, d in zip(axes, dists, strict=True):
        ok, bad = _values(d, mission, "success"), _values(d, mission, "failure")
        lo = min([d.min, *([d.nominal] if d.nominal is not None else [])])
        hi = max([d.max, *([d.nominal] if d.nominal is not None else [])])
        span = (lo - 0.5, hi + 0.5) if hi - lo < 1e-9 else (lo, hi)
        bins = min(30, max(5, round(2 * math.sqrt(d.n))))
        ax.hist([ok, bad], bins=bins, range=span, stacked=True,
                color=[OK_COLOUR, FAIL_COLOUR], label=["success", "failure"])
        if d.nominal is not None:
            ax.axvline(d.nominal, color=NOMINAL_COLOUR, linestyle="--", linewidth=1.5,
                       label="nominal")
        ax.set_xlabel(f"{d.label} ({d.unit})")
        ax.set_ylabel("trials")
    axes[0].legend(fontsize="small")
    return _png(fig)


def _outcome_against(best: Separation, mission: Sequence[TrialRecord]) -> bytes:
    fig, (ax,) = _new_figure(1)
    if best.kind == "categorical":
        labels = [v for v, _, _ in best.per_value]
        fails = [k for _, _, k in best.per_value]
        oks = [n - k for _, n, k in best.per_value]
        ax.bar(labels, oks, color=OK_COLOUR, label="success")
        ax.bar(labels, fails, bottom=oks, color=FAIL_COLOUR, label="failure")
        ax.set_xlabel(best.condition)
        ax.set_ylabel("trials")
    else:
        from gcs.campaign.summary import FAULT_COUNT

        for outcome, y, colour in (("success", 0.0, OK_COLOUR), ("failure", 1.0, FAIL_COLOUR)):
            xs, ys = [], []
            for r in mission:
                if r.outcome != outcome:
                    continue
                v = len(r.faults) if best.condition == FAULT_COUNT else r.conditions.get(
                    best.condition)
                if isinstance(v, int | float) and not isinstance(v, bool):
                    xs.append(float(v))
                    # a fixed jitter from the trial index, so coincident points show and the
                    # page is the same every time
                    ys.append(y + (zlib.crc32(str(r.trial).encode()) % 1000 / 1000 - 0.5) * 0.3)
            ax.scatter(xs, ys, s=16, color=colour, label=outcome)
        ax.set_yticks([0.0, 1.0], ["success", "failure"])
        ax.set_ylim(-0.5, 1.5)
        ax.set_xlabel(best.condition)
    ax.legend(fontsize="small")
    return _png(fig)
