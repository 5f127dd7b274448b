"""Every benchmark figure the README and the docs quote is the one in benchmarks/results.json.

A figure is marked where it stands with the results.json key it comes from, in an HTML comment
just before the number (invisible on GitHub):

    <!--bench:sitl_rss_at_real_time-->60.9 MB         the benchmark's "value"
    <!--bench:sitl_rss_at_real_time.target-->80 MB    another field (dotted path)
    <!--bench:KEY.real_time_factor_at_400_hz/100-->   divided by a number ...
    <!--bench:KEY/KEY2.peer-->                        ... or by another figure

The number must equal the figure rounded as it is written: to its decimals (``60.9``), or,
for a whole number ending in zeros, to as many places as there are zeros (``37,900`` for
37,899). And in the parts of the docs about speed (a section whose heading says "speed", or a
paragraph that names the benchmarks) no measured figure goes unmarked.
"""

from __future__ import annotations

import json
import re
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RESULTS = json.loads((ROOT / "benchmarks" / "results.json").read_text(encoding="utf-8"))
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

_MARK = re.compile(r"<!--bench:([^>]+?)-->(\**)(-?\d[\d,]*(?:\.\d+)?)")
_NUMBER = r"(?<![\w.,/-])(\d[\d,]*(?:\.\d+)?)"
# Units only a measurement of this project's speed or size carries, in the speed passages.
_MEASURED = re.compile(_NUMBER + r"\s?(?:steps/s|vehicle-steps/s|datagrams/s|% of a core|MB\b"
                       r"|µs|×\s?real time|x real time)")
_FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def figure(path: str) -> float:
    """The value ``path`` names in results.json: ``KEY[.FIELD...][/DIVISOR]``."""
    numerator, _, divisor = path.partition("/")
    value = _lookup(numerator)
    if divisor:
        value /= float(divisor) if re.fullmatch(r"\d+(\.\d+)?", divisor) else _lookup(divisor)
    return value


def _lookup(path: str) -> float:
    key, *fields = path.split(".")
    assert key in RESULTS, f"{key!r} is not a benchmark in results.json"
    node = RESULTS[key]
    node = node.get("value") if not fields else node
    for field in fields:
        assert isinstance(node, dict) and field in node, f"results.json {key}: no {field!r}"
        node = node[field]
    assert isinstance(node, (int, float)) and not isinstance(node, bool), \
        f"results.json {path}: {node!r} is not a number"
    return float(node)


def rounded(value: float, places: int) -> Decimal:
    """``value`` rounded half up to ``places`` decimals (negative: tens, hundreds...), as a
    reader rounds the figure printed in results.json (8.45 is 8.5)."""
    return Decimal(repr(value)).quantize(Decimal(1).scaleb(-places), rounding=ROUND_HALF_UP)


def matches(written: str, value: float) -> bool:
    """``written`` is ``value`` at the rounding it is written with."""
    number = Decimal(written.replace(",", ""))
    if "." in written:
        return rounded(value, len(written.split(".")[1])) == number
    whole = written.replace(",", "")
    zeros = len(whole) - len(whole.rstrip("0")) if whole != "0" else 0
    return any(rounded(value, -places) == number for places in range(zeros + 1))


def marks(page: Path) -> list[tuple[int, str, str]]:
    text = page.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start()) + 1, m.group(1), m.group(3))
            for m in _MARK.finditer(text)]


def speed_passages(text: str) -> list[str]:
    """The paragraphs of a page about speed: under a heading that says "speed", or naming
    the benchmarks themselves."""
    out, in_speed = [], False
    # Paragraphs, and each item of a list on its own.
    for block in re.split(r"\n\s*\n|\n(?=- )", _FENCE.sub("", text)):
        heading = re.match(r"^#{1,6}\s+(.*)", block)
        if heading:
            in_speed = "speed" in heading.group(1).lower()
        if in_speed or re.search(r"make bench|benchmarks[./]|results\.json", block):
            out.append(block)
    return out


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_marked_figure_is_the_one_in_results_json(page: Path):
    wrong = []
    for line, path, written in marks(page):
        value = figure(path)
        if not matches(written, value):
            wrong.append(f"line {line}: {written} for {path}, results.json says {value:g}")
    assert not wrong, f"{page.relative_to(ROOT)}:\n" + "\n".join(wrong)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_measured_figure_goes_unmarked(page: Path):
    unmarked = []
    for block in speed_passages(page.read_text(encoding="utf-8")):
        bare = _MARK.sub("", block)  # the marked figures out; what remains must not measure
        for m in _MEASURED.finditer(bare):
            unmarked.append(m.group(0))
    assert not unmarked, (f"{page.relative_to(ROOT)}: figures of speed or size not marked with "
                          "their results.json key: " + ", ".join(unmarked))


def test_the_figures_users_compare_are_marked_in_the_readme():
    """The README's speed table quotes each headline benchmark, SITL memory and CPU included."""
    keys = {path.split(".")[0].split("/")[0] for _, path, _ in marks(ROOT / "README.md")}
    for key in ("sitl_rss_at_real_time", "sitl_cpu_at_real_time", "sitl_speedup_flat_out",
                "lockstep_bridge_inspection", "rk4_steps_per_s_air", "estimator_update_us"):
        assert key in keys, key


def test_the_rounding_rule_is_strict():
    assert matches("60.9", 60.94) and not matches("61.4", 60.9)
    assert matches("37,900", 37899) and not matches("37,900", 37840)
    assert matches("230", 230.4) and not matches("230", 60.9)
    assert matches("0.06", 1.872 / 30) and not matches("0.6", 1.872 / 30)
    assert matches("8.5", 8.45) and not matches("8.4", 8.45)
