"""The ray engine against a real Ray head that this module starts on 127.0.0.1 (``ray start
--head --block`` as a subprocess, token authentication on, usage statistics off): the same
seeded smoke campaign on Ray and on the local engine gives the same records bit for bit,
with one trial's worker killed for real (``os._exit``) and retried; a worker that dies twice
gives an infrastructure record; a wrong address and a missing Ray are one line each."""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from gcs import cli
from gcs.campaign.conditions import parse_vary
from gcs.campaign.errors import CampaignUsageError
from gcs.campaign.local import LocalEngine
from gcs.campaign.ray_engine import LOOPBACK_ENV, RAY_MISSING, RayEngine
from gcs.campaign.record import TrialRecord
from gcs.campaign.runner import load_plan, run_campaign
from gcs.campaign.trial import DIE_ON_TRIAL_ENV, TrialTask

VARY = ["current_speed_m_s=0:0.3", "current_dir_deg=0:360", "aerial_pack=0.9:1.0",
        "mass=0.98:1.02", "faults_per_min=0:2"]
TRIALS = 3
SEED = 11
DIES_ONCE = 1  # the trial whose first Ray worker dies (0 and 2 fly once)
# Nothing leaves the machine: Ray on loopback only (gcs.campaign.ray_engine), no usage stats.
QUIET_RAY = {LOOPBACK_ENV: "0", "RAY_USAGE_STATS_ENABLED": "0"}
# The module's set-up flies the local campaign and starts the head (about 20 s on an idle
# 2-core machine, more beside the rest of make test): past pytest's 120 s per test.
pytestmark = pytest.mark.timeout(300)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Head:
    address: str
    process: subprocess.Popen[bytes]


def _tree(pid: int) -> set[int]:
    """``pid`` and every process below it (from /proc)."""
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        found.add(p)
        for task in Path(f"/proc/{p}/task").glob("*"):
            with contextlib.suppress(OSError):
                todo += [int(c) for c in (task / "children").read_text().split()]
    return found


def _listening(pids: set[int]) -> list[tuple[str, str]]:
    """(local address, process) of every TCP and UDP socket those processes listen on."""
    out = subprocess.run(["ss", "-tulnpH"], capture_output=True, text=True, check=True).stdout
    found = []
    for line in out.splitlines():
        owners = {int(p) for p in re.findall(r"pid=(\d+)", line)}
        if owners & pids:
            found.append((line.split()[4], line.split()[-1]))
    return found


@pytest.fixture(scope="module")
def head(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Head]:
    port = _free_port()
    token = secrets.token_hex(16)  # the head and this driver share it, nobody else
    env = {**os.environ, **QUIET_RAY, "RAY_AUTH_TOKEN": token}
    env.pop("RAY_ADDRESS", None)
    log = tmp_path_factory.mktemp("ray-head") / "head.log"
    with log.open("wb") as out:
        process = subprocess.Popen(
            [sys.executable, "-c", "from ray.scripts.scripts import main; main()", "start",
             "--head", "--block", "--node-ip-address=127.0.0.1", f"--port={port}",
             "--include-dashboard=false", "--disable-usage-stats", "--num-cpus=2",
             f"--object-store-memory={200 * 2**20}"],
            env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    mp = pytest.MonkeyPatch()
    try:
        for key, value in {**QUIET_RAY, "RAY_AUTH_TOKEN": token}.items():
            mp.setenv(key, value)
        mp.delenv("RAY_ADDRESS", raising=False)
        deadline = time.monotonic() + 60.0
        while True:  # the head is up when its GCS port answers
            assert process.poll() is None, log.read_text()[-2000:]
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 1):
                break
            assert time.monotonic() < deadline, log.read_text()[-2000:]
            time.sleep(0.25)
        yield Head(f"127.0.0.1:{port}", process)
    finally:
        mp.undo()
        # Our own head only, by its id: SIGTERM lets ray start stop its processes.
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        with contextlib.suppress(ProcessLookupError):  # anything of its group left over
            os.killpg(process.pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def local_records(tmp_path_factory: pytest.TempPathFactory) -> list[TrialRecord]:
    out = tmp_path_factory.mktemp("local") / "campaign"
    return run_campaign("smoke", trials=TRIALS, seed=SEED, vary=VARY,
                        engine=LocalEngine(workers=2), out=out).records


def test_ray_gives_the_local_engines_records_bit_for_bit(
        head: Head, local_records: list[TrialRecord], tmp_path: Path) -> None:
    sockets: list[tuple[str, str]] = []

    def seen(record: TrialRecord) -> None:
        if not sockets:  # while the driver is connected and the workers are alive
            sockets.extend(_listening(_tree(head.process.pid)))

    engine = RayEngine(address=head.address,
                       runtime_env={"env_vars": {DIE_ON_TRIAL_ENV: str(DIES_ONCE)}})
    result = run_campaign("smoke", trials=TRIALS, seed=SEED, vary=VARY, engine=engine,
                          out=tmp_path / "ray", on_record=seen)
    on_ray = result.records
    assert [r.deterministic_part() for r in on_ray] == \
        [r.deterministic_part() for r in local_records]
    # Not a vacuous comparison: real, differing flights (a pack at 90 % may fail one).
    assert all(r.outcome != "infrastructure" and r.sim_s for r in on_ray), \
        [r.reason for r in on_ray]
    assert len({r.conditions["sitl_seed"] for r in on_ray}) == TRIALS
    # The trial whose worker was killed was flown again by a fresh one, the rest once.
    assert [r.attempt for r in on_ray] == [2 if i == DIES_ONCE else 1 for i in range(TRIALS)]
    stored = [TrialRecord.from_json(line) for line in
              (tmp_path / "ray" / "records.jsonl").read_text().splitlines()]
    assert sorted(r.trial for r in stored) == list(range(TRIALS))
    # Everything the head's processes (its GCS, raylet, agents, workers) listen on is
    # loopback. (Not this driver's process: other test files' sockets may share it.)
    assert sockets and any("gcs_server" in who for _, who in sockets), sockets
    assert all(re.match(r"(\[::ffff:)?127\.", where) for where, _ in sockets), sockets


def test_a_worker_that_dies_twice_is_an_infrastructure_record(head: Head) -> None:
    path, _ = load_plan("smoke")
    task = TrialTask(str(path), SEED, 1, parse_vary(VARY))
    records: list[TrialRecord] = []
    RayEngine(address=head.address,
              runtime_env={"env_vars": {DIE_ON_TRIAL_ENV: "1:always"}}).run([task], records.append)
    [record] = records
    assert record.outcome == "infrastructure" and record.attempt == 2
    assert record.reason is not None and "died on each of 2 attempts" in record.reason
    assert "\n" not in record.reason
    assert record.conditions["sitl_seed"]  # the drawn conditions, to fly it again later


def test_a_wrong_address_is_one_line_and_exit_1(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    port = _free_port()  # nothing listens there
    code = cli.main(["campaign", "smoke", "--trials", "1", "--engine", "ray", "--address",
                     f"127.0.0.1:{port}", "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err.strip()
    assert code == 1
    assert err == (f"amphib-gcs campaign: cannot reach the Ray cluster at 127.0.0.1:{port}: "
                   "Connection refused (is ray start --head running there?)")
    assert not (tmp_path / "c").exists()  # refused before anything was written


def test_without_ray_the_message_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    with pytest.raises(CampaignUsageError) as info:
        RayEngine(address=None)
    assert str(info.value) == RAY_MISSING
