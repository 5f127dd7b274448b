"""Progress of long transfers: the ``progress`` callback of ``Vehicle.upload_mission``,
``download_mission`` and ``fetch_params``, and the bars ``amphib-gcs`` draws from it on a
terminal (a pseudo-terminal here, against a real SITL) and not in a pipe or with -q."""

from __future__ import annotations

import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from firmware_sim.testing import SitlProcess
from gcs import lockstep
from protocols.mission import MissionItem

ROOT = Path(__file__).resolve().parents[1]
HOME = (51.7463, -1.2585)
N_ITEMS = 300


def _items(n: int) -> list[MissionItem]:
    out = [MissionItem(seq=0, frame=0, command=16, x=round(HOME[0] * 1e7),
                       y=round(HOME[1] * 1e7), z=56.0)]
    for i in range(1, n):
        out.append(MissionItem(seq=i, frame=3, command=16, x=round((HOME[0] + i * 1e-6) * 1e7),
                               y=round(HOME[1] * 1e7), z=5.0))
    return out


def _waypoints(path: Path, n: int) -> Path:
    lines = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME[0]}\t{HOME[1]}\t56\t1"]
    lines += [f"{i}\t0\t3\t16\t0\t0\t0\t0\t{HOME[0] + i * 1e-6:.7f}\t{HOME[1]}\t5\t1"
              for i in range(1, n)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_the_callback_counts_each_stage_up_to_its_total() -> None:
    calls: list[tuple[str, int, int | None]] = []

    async def main(ls: lockstep.Lockstep) -> tuple[int, int]:
        vehicle = await ls.station.wait_vehicle(1)
        record = lambda stage, done, total: calls.append((stage, done, total))  # noqa: E731
        await vehicle.upload_mission(_items(40), progress=record)
        held = await vehicle.download_mission(progress=record)
        params = await vehicle.fetch_params(progress=record)
        return len(held), len(params)

    held, params = lockstep.run(main, links=("wired",))
    assert held == 40
    stages = list(dict.fromkeys(stage for stage, _d, _t in calls))
    assert stages == ["mission upload", "mission verify", "mission download", "parameters"]
    for stage, total in (("mission upload", 40), ("mission verify", 40),
                         ("mission download", 40), ("parameters", params)):
        mine = [(d, t) for s, d, t in calls if s == stage]
        assert mine[-1] == (total, total), stage
        assert [d for d, _t in mine] == sorted(d for d, _t in mine), stage  # never back
        assert len(mine) > 3, stage  # as it went, not only at the end
        assert all(t in (None, total) for _d, t in mine)


def _run_on_pty(args: list[str]) -> tuple[int, str, str]:
    """Run amphib-gcs with its stderr on a pseudo-terminal: (code, stdout, what the terminal
    got)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen([sys.executable, "-m", "gcs", *args], stdout=subprocess.PIPE,
                            stderr=slave, text=True, cwd=ROOT)
    os.close(slave)
    got = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # EIO: the child has closed the terminal
            break
        if not chunk:
            break
        got += chunk
    os.close(master)
    assert proc.stdout is not None
    with proc.stdout:
        out = proc.stdout.read()
    return proc.wait(timeout=120), out, got.decode(errors="replace")


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    with SitlProcess(tmp_path_factory.mktemp("state"), speedup=4, zenoh=False) as s:
        yield s


def _wired(sitl: SitlProcess) -> list[str]:
    return ["--connect", f"wired=udpin:127.0.0.1:{sitl.ground_port('wired')}"]


def test_bars_on_a_terminal(sitl: SitlProcess, tmp_path: Path) -> None:
    big = _waypoints(tmp_path / "big.waypoints", N_ITEMS)
    code, out, tty = _run_on_pty(["upload", str(big), *_wired(sitl)])
    assert code == 0 and f"uploaded {N_ITEMS} items" in out, tty
    counts = [int(n) for n in re.findall(rf"mission upload:.*?\| *(\d+)/{N_ITEMS} ", tty)]
    assert len(counts) >= 2 and counts == sorted(counts), tty[:2000]
    assert re.search(rf"mission verify:.*?\d+/{N_ITEMS} ", tty), tty[-2000:]
    code, out, tty = _run_on_pty(["download", str(tmp_path / "held.waypoints"), *_wired(sitl)])
    assert code == 0 and re.search(rf"mission download:.*?\d+/{N_ITEMS} ", tty), tty[-2000:]
    code, out, tty = _run_on_pty(["params", *_wired(sitl)])
    assert code == 0 and "BATT_CAPACITY" in out
    assert re.search(r"parameters:.*?\d+/\d+ \[", tty), tty
    # -q: no bar, even on a terminal.
    code, out, tty = _run_on_pty(["-q", "params", *_wired(sitl)])
    assert code == 0 and "BATT_CAPACITY" in out and "parameters:" not in tty, tty


def test_no_bars_in_a_pipe(sitl: SitlProcess, tmp_path: Path) -> None:
    big = _waypoints(tmp_path / "big.waypoints", N_ITEMS)
    done = subprocess.run([sys.executable, "-m", "gcs", "upload", str(big), *_wired(sitl)],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0 and f"uploaded {N_ITEMS} items" in done.stdout, done.stderr
    assert done.stderr == ""
    done = subprocess.run([sys.executable, "-m", "gcs", "params", "BATT_CAPACITY",
                           *_wired(sitl)], capture_output=True, text=True, timeout=120,
                          cwd=ROOT)
    assert done.returncode == 0 and done.stderr == ""
    assert re.fullmatch(r"BATT_CAPACITY +\d+\n", done.stdout), done.stdout
