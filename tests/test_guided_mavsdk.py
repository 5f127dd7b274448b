"""MAVSDK's goto_location gives an AMSL altitude (DO_REPOSITION, COMMAND_INT, MAV_FRAME_GLOBAL):
the vehicle goes to that altitude, not to that many metres above home. The SITL runs as a
subprocess at 10x over UDP on loopback, MAVSDK-Python 4.x in a process of its own
(tests/interop/mavsdk_goto.py), as tests/test_sitl_interop.py runs it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from firmware_sim.testing import SitlProcess

ROOT = Path(__file__).parents[1]
BIG_PACK = ("--param", "lipo_capacity_mah=3000")  # as tests/test_sitl_interop.py


@pytest.mark.timeout(180)
def test_mavsdk_goto_location_in_amsl_reaches_the_altitude_asked(tmp_path):
    with SitlProcess(tmp_path / "state", speedup=10.0, extra_args=BIG_PACK) as sitl:
        proc = subprocess.Popen([sys.executable, str(ROOT / "tests" / "interop" /
                                                     "mavsdk_goto.py"),
                                 f"udpin://127.0.0.1:{sitl.ground_port('wired')}"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        stdout, stderr = proc.communicate(timeout=150)
    log = list(sitl.log_lines)  # after the SITL stopped: all its log
    assert proc.returncode == 0, stdout[-2000:] + stderr[-2000:] + "\n".join(log[-10:])
    lines = [ln for ln in stdout.splitlines() if not ln.startswith("\x1b")]
    assert lines[:3] == ["connected", "took off", "reached the point"], stdout[-2000:]
    rel, amsl, home, highest = (float(v) for v in lines[3].split()[1:])
    assert highest <= 7.0, f"climbed to {highest} m above home on the way"
    assert abs(rel - 6.0) <= 1.0  # home AMSL + 6 is 6 m above home
    assert abs(amsl - (home + 6.0)) <= 1.0
