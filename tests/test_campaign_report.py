"""report.html in a real browser: headless Chromium from the system packages (``make test``
installs it) renders a report written from real lockstep flights of the smoke plan, shows
its numbers as the summary prints them, lays its plots out with pixels in them, and asks the
network for nothing.

The records come from flights of the smoke plan: two that fly it (sensor seeds 3 and 5) and
two the ground station refuses before takeoff (an aerial pack smaller than the plan's budget
assumes), converted here from the sequencer's ``FlightSummary``; and one infrastructure
error. Chromium runs with every host name unresolvable and no proxy, so even its own
background requests go nowhere; its net log tells the page's requests (initiator: the page's
origin) from the browser's own ("not an origin")."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

import missions
from gcs import lockstep
from gcs.campaign.command import summary_lines
from gcs.campaign.record import TrialRecord
from gcs.campaign.report import FAIL_COLOUR, OK_COLOUR, render_report, write_report
from gcs.campaign.summary import CampaignSummary, nominal_from_plan, summarize
from gcs.sequencer import FlightSummary
from missions.ready import ready_plans

PLOTS = ("plot-time", "plot-energy", "plot-dark", "plot-separation")
WIDTH = 1000
# What the page's own script would need to report its layout: injected into a copy only, the
# report itself has no script.
MEASURE = """<script>
window.addEventListener("load", () => {
  const out = {height: document.documentElement.scrollHeight, plots: {}};
  for (const f of document.querySelectorAll("figure")) {
    const img = f.querySelector("img"), r = img.getBoundingClientRect();
    out.plots[f.id] = {complete: img.complete, natural: [img.naturalWidth, img.naturalHeight],
                       rect: [r.left + scrollX, r.top + scrollY, r.width, r.height]};
  }
  const pre = document.createElement("pre");
  pre.id = "layout"; pre.textContent = JSON.stringify(out); document.body.append(pre);
});
</script>"""


def chromium_binary() -> str:
    found = shutil.which("chromium") or shutil.which("chromium", path="/usr/bin")
    assert found, ("chromium is not installed: `make test` installs it (apt-get install "
                   "chromium); this test needs a real browser")
    return found


def chromium(tmp: Path, url: str, *args: str) -> str:
    """Run headless Chromium on ``url`` with the network closed; its stdout."""
    profile = tmp / f"profile-{len(list(tmp.glob('profile-*')))}"
    cmd = [chromium_binary(), "--headless", "--disable-gpu", "--no-sandbox",
           "--disable-dev-shm-usage", "--no-first-run", "--no-default-browser-check",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-extensions", "--no-pings", "--no-proxy-server",
           "--host-resolver-rules=MAP * ~NOTFOUND", f"--user-data-dir={profile}",
           "--force-device-scale-factor=1", "--hide-scrollbars", *args, url]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def page_requests(net_log: Path) -> list[str]:
    """The URLs the page itself asked for (not the browser's own background requests)."""
    log = json.loads(net_log.read_text())
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    jobs = [e.get("params", {}) for e in log["events"] if e["type"] == start]
    # a job's begin carries its URL and initiator, its end neither
    return [p["url"] for p in jobs if "url" in p and p.get("initiator") != "not an origin"]


# -- the records: real flights ----------------------------------------------------------------


def to_record(summary: FlightSummary, trial: int, conditions: dict, capacity: dict[str, float]
              ) -> TrialRecord:
    failed = next((p for p in summary.phases if not p.ok), None)
    used = {"aerial": float(summary.batteries.get("0", {}).get("consumed_mah") or 0.0),
            "aquatic": float(summary.batteries.get("1", {}).get("consumed_mah") or 0.0)}
    dark_s: dict[str, float] = {}
    dark_n: dict[str, int] = {}
    for p in summary.phases:
        for d in p.dark:
            dark_s[d["band"]] = dark_s.get(d["band"], 0.0) + d["duration_s"]
            dark_n[d["band"]] = dark_n.get(d["band"], 0) + 1
    if summary.phases:
        for band in ("2g4", "40m"):
            dark_s.setdefault(band, 0.0)
            dark_n.setdefault(band, 0)
    return TrialRecord(
        plan=summary.plan, campaign_seed=14, trial=trial, conditions=conditions, faults=[],
        outcome="success" if summary.ok else "failure", reason=summary.reason,
        failed_phase=failed.index if failed else None,
        failed_phase_name=failed.name if failed else None, sim_s=summary.time_s,
        phase_sim_s=[p.sim_s for p in summary.phases], dark_periods=dark_n, dark_s=dark_s,
        energy_used_mah=used,
        energy_margin_mah={k: capacity[k] - used[k] for k in used}, wall_s=0.0)


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[CampaignSummary, Path]:
    plan = missions.load_ready("smoke")
    vehicle = plan.vehicles[0]
    records = []
    for trial, (seed, aerial) in enumerate([(3, 400), (5, 400), (4, 230), (6, 300)]):
        s = lockstep.fly_plan(plan, seed=seed, params={"lipo_capacity_mah": str(aerial)})
        records.append(to_record(s, trial, {"sitl_seed": seed, "aerial_pack_mah": aerial,
                                            "fluid": "fresh"},
                                 {"aerial": aerial, "aquatic": vehicle.aquatic_battery_mah}))
    records.append(TrialRecord(plan="smoke", campaign_seed=14, trial=4, conditions={},
                               faults=[], outcome="infrastructure",
                               reason="worker died twice (exit -9)"))
    assert [r.outcome for r in records] == ["success", "success", "failure", "failure",
                                            "infrastructure"]
    summary = summarize(records, nominal_from_plan(plan))
    out = tmp_path_factory.mktemp("report")
    return summary, write_report(summary, records, out / "report.html")


@pytest.fixture(scope="module")
def rendered(report: tuple[CampaignSummary, Path]) -> tuple[str, list[str]]:
    """The DOM after rendering, and the page's requests while it loaded."""
    _, path = report
    net = path.parent / "net.json"
    dom = chromium(path.parent, path.as_uri(), f"--log-net-log={net}", "--dump-dom")
    return dom, page_requests(net)


@pytest.fixture(scope="module")
def layout(report: tuple[CampaignSummary, Path]) -> dict:
    _, path = report
    measured = path.with_name("measured.html")
    measured.write_text(path.read_text().replace("</body>", MEASURE + "</body>"))
    dom = chromium(path.parent, measured.as_uri(), f"--window-size={WIDTH},900",
                   "--virtual-time-budget=3000", "--dump-dom")
    found = re.search(r'<pre id="layout">(.*?)</pre>', dom, re.S)
    assert found, "the measuring script did not run"
    return json.loads(found.group(1).replace("&quot;", '"'))


# -- the tests --------------------------------------------------------------------------------


def test_the_rendered_page_shows_the_numbers_as_printed(
        report: tuple[CampaignSummary, Path], rendered: tuple[str, list[str]]) -> None:
    summary, _ = report
    dom, _ = rendered
    assert summary.rate_text() == (
        "success rate 50.0 % (2 of 4), 95 % Wilson interval 15.0 % to 85.0 %")
    assert summary.rate_text() in summary.lines()
    assert f'<p class="rate" id="rate">{summary.rate_text()}</p>' in dom
    assert "5 trials: 2 succeeded, 2 failed; infrastructure errors: 1 (not in the rate)" in dom
    # the two refusals are one reason once their numbers are #
    assert ("the plan's budget assumes a # mAh aerial pack, but vehicle # has # mAh "
            "(BATT_CAPACITY)") in dom.replace("&#x27;", "'").replace("&#39;", "'")
    # the pack size separates them perfectly, and ranks first
    assert summary.separation[0].condition == "aerial_pack_mah"
    assert re.search(r'<table id="separation">.*?<td>aerial_pack_mah</td><td class="n">0.50'
                     r'</td><td class="n">0.00</td>', dom, re.S)
    for plot in PLOTS:
        assert re.search(rf'<figure id="{plot}"><img src="data:image/png;base64,', dom), plot


def test_nothing_leaves_the_page(report: tuple[CampaignSummary, Path],
                                 rendered: tuple[str, list[str]], tmp_path: Path) -> None:
    _, path = report
    text = path.read_text()
    assert not re.search(r"https?:|ftp:|url\(|@import", text, re.I)
    assert "<script" not in text.lower()
    assert re.findall(r'(?:src|href)="([^"]*)"', text) == [
        f"data:image/png;base64,{m}" for m in re.findall(r'src="data:image/png;base64,([^"]*)"',
                                                          text)]
    _, requests = rendered
    assert requests == []
    # and the net log does see a page that fetches: the check above can fail
    probe = tmp_path / "probe.html"
    probe.write_text('<html><body><img src="http://campaign.invalid/x.png"></body></html>')
    net = tmp_path / "net.json"
    chromium(tmp_path, probe.as_uri(), f"--log-net-log={net}", "--dump-dom")
    assert page_requests(net) == ["http://campaign.invalid/x.png"]


def test_each_plot_is_decoded_and_laid_out(report: tuple[CampaignSummary, Path],
                                           layout: dict) -> None:
    _, path = report
    text = path.read_text()
    assert set(layout["plots"]) == set(PLOTS)
    for plot in PLOTS:
        box = layout["plots"][plot]
        png = base64.b64decode(re.search(
            rf'<figure id="{plot}"><img src="data:image/png;base64,([^"]*)"', text).group(1))
        size = [int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")]
        assert box["complete"] and box["natural"] == size, (plot, box)
        _, _, w, h = box["rect"]
        assert w > 200 and h > 150, (plot, box)


def test_the_screenshot_has_the_plots_in_their_places(report: tuple[CampaignSummary, Path],
                                                      layout: dict) -> None:
    _, path = report
    shot = path.with_name("shot.png")
    chromium(path.parent, path.as_uri(), f"--window-size={WIDTH},{layout['height']}",
             f"--screenshot={shot}")
    pixels = imread(shot)[..., :3]  # floats in 0..1
    assert pixels.shape[1] == WIDTH

    def share_of(colour: str, region: np.ndarray) -> float:
        rgb = np.array([int(colour[i:i + 2], 16) / 255 for i in (1, 3, 5)])
        return float(np.mean(np.all(np.abs(region - rgb) < 0.06, axis=-1)))

    for plot in PLOTS:
        x, y, w, h = (round(v) for v in layout["plots"][plot]["rect"])
        region = pixels[y:y + h, x:x + w]
        assert region.shape[:2] == (h, w), plot  # inside the screenshot
        assert np.mean(np.any(region < 0.9, axis=-1)) > 0.03, plot  # not blank
        assert share_of(OK_COLOUR, region) > 0.0005, plot  # the successes are drawn
    for plot in ("plot-time", "plot-energy", "plot-separation"):
        x, y, w, h = (round(v) for v in layout["plots"][plot]["rect"])
        assert share_of(FAIL_COLOUR, pixels[y:y + h, x:x + w]) > 0.0005, plot
    # the text above the first plot is not a plot: none of the successes' colour there
    top = round(layout["plots"]["plot-time"]["rect"][1])
    assert share_of(OK_COLOUR, pixels[:top]) == 0.0


# -- pages without a browser: the cases with nothing to plot ----------------------------------


def plain(trial: int, outcome: str, fluid: str) -> TrialRecord:
    return TrialRecord(plan="smoke", campaign_seed=1, trial=trial, conditions={"fluid": fluid},
                       faults=[], outcome=outcome,  # type: ignore[arg-type]
                       reason=None if outcome == "success" else f"phase 1 took {trial}.5 s",
                       sim_s=30.0 + trial, energy_margin_mah={"aerial": 150.0 + trial})


def test_a_page_with_nothing_to_separate_or_nothing_flown() -> None:
    records = [plain(i, "success", "fresh") for i in range(3)]
    page = render_report(summarize(records, None), records)
    assert "nothing separates: all 3 mission trials succeeded" in page
    assert 'id="plot-separation"' not in page and 'id="plot-time"' in page
    assert "No failures." in page
    records = [plain(0, "infrastructure", "fresh")]
    page = render_report(summarize(records, None), records)
    assert "success rate: no mission trials" in page and "<img" not in page


def test_a_categorical_condition_plotted_by_value() -> None:
    records = [plain(i, "failure" if i % 2 else "success", "sea" if i % 2 else "fresh")
               for i in range(6)]
    summary = summarize(records, None)
    assert summary.separation[0].condition == "fluid"
    page = render_report(summary, records)
    assert re.search(r'<figure id="plot-separation"><img src="data:image/png;base64,', page)
    assert "failed: sea 3 of 3, fresh 0 of 3" in page
    assert render_report(summary, list(reversed(records))) == page  # the same bytes each time


def test_without_matplotlib_the_page_keeps_its_numbers_and_says_the_plots_are_left_out(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # pip install -e . without the plot extra: matplotlib cannot be imported.
    for name in ("matplotlib", "matplotlib.figure"):
        monkeypatch.setitem(sys.modules, name, None)
    records = [plain(i, "failure" if i % 2 else "success", "sea" if i % 2 else "fresh")
               for i in range(6)]
    page = render_report(summarize(records, None), records)
    assert "<img" not in page and "failed: sea 3 of 3, fresh 0 of 3" in page
    for plot_id in ("plot-time", "plot-separation"):
        assert re.search(rf'<p class="note" id="{plot_id}">[^<]*the plots are left out: they '
                         r"need matplotlib, the plot extra", page)
    lines = summary_lines(records, ready_plans()["smoke"], tmp_path)
    assert lines[-1] == (f"report: {tmp_path / 'report.html'} (the plots are left out: they "
                         "need matplotlib, the plot extra (pip install -e '.[plot]'))")
