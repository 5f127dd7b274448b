"""``make demo`` as a user runs it: a SITL subprocess and the bridge-inspection plan flown over
the two radios, to the end, with its tlogs, plot and summary written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_make_demo_flies_the_bridge_plan_to_the_end(tmp_path: Path):
    out = tmp_path / "demo-out"
    # at 20x rather than the default 10x: the same flight (the ground station runs on the
    # vehicle's clock), in half the wall time where the machine keeps up
    done = subprocess.run([sys.executable, "-m", "gcs.demo", "--out", str(out), "--speedup",
                           "20"],
                          capture_output=True, text=True, timeout=220)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] and summary["plan"] == "bridge-inspection"
    assert [p["ok"] for p in summary["phases"]] == [True, True, True]
    assert {p.name for p in out.glob("*.tlog")} == {"2g4.tlog", "40m.tlog"}
    assert (out / "flight.png").stat().st_size > 10_000
    assert "every phase succeeded" in done.stdout
