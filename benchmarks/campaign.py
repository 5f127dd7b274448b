"""Campaigns: how many trials an hour a core flies, and what the engines cost.

- ``campaign_smoke_trials_per_hour_per_core`` and ``campaign_bridge_trials_per_hour_per_core``:
  ``run_trial`` in this process, one trial after another on one core (a warm-up trial
  first, so imports and the first flight's set-up are not counted), 3600 / the mean wall
  seconds of a trial. The trials draw conditions (current, packs, mass, radio faults).
- ``campaign_two_workers_speedup``: the same smoke trials on the local engine with 2 worker
  processes against 1, the wall time of the whole ``run`` (workers started inside it), 1
  over 2 (target 1.8x on a 2-core machine). Beside it, ``machine_two_process_speedup``:
  what this machine gives two processes of plain Python arithmetic against one process
  doing both (no I/O, no memory traffic, the median of 3), the ceiling any two workers
  here can reach; ``of_machine_pct`` is the campaign's speedup over that ceiling.
- ``campaign_ray_overhead_pct``: the same trials on the ray engine against the local engine,
  both with 2 workers, each whole ``run`` timed (workers started inside it); the Ray
  cluster itself (a head on 127.0.0.1 started by ``ray.init``) is up before, as it is
  when a campaign is submitted to one. Each engine's share is the worker-seconds not spent
  inside a trial (starting workers, handing out tasks, the last round's idle worker) over
  the trials' own seconds; the overhead is Ray's share less the local engine's (target at
  most 5 %), so that how fast the trials themselves ran in each (the machine's other load)
  does not count.

On a machine shared with other work the wall times carry its load: each figure is one run.
"""

from __future__ import annotations

import logging
import os
import statistics
import time
from pathlib import Path
from typing import Any

VARY = ["current_speed_m_s=0:0.3", "current_dir_deg=0:360", "aerial_pack=0.9:1.0",
        "mass=0.98:1.02", "faults_per_min=0:1"]
SEED = 3
SMOKE_TRIALS = 4  # timed in process, after one warm-up
BRIDGE_TRIALS = 2
ENGINE_TRIALS = 20  # per engine run: 10 rounds of 2 workers (a campaign is hundreds)


CALIBRATION_LOOPS = 12_000_000  # about 1.5 s of one core here


def _arithmetic(n: int) -> int:
    """Plain Python work for the machine's two-process ceiling (no I/O, no allocation)."""
    total = 0
    for i in range(n):
        total += i * i % 7
    return total


def _two_process_speedup(repeats: int = 3) -> float:
    """One process doing the work twice over two processes doing it once each, spawned
    as the local engine's workers are: the median of ``repeats``."""
    import multiprocessing
    ctx = multiprocessing.get_context("spawn")
    ratios = []
    with ctx.Pool(2) as pool:
        pool.map(_arithmetic, [1000, 1000])  # both started before timing
        for _ in range(repeats):
            t0 = time.perf_counter()
            pool.apply(_arithmetic, (2 * CALIBRATION_LOOPS,))
            one = time.perf_counter() - t0
            t0 = time.perf_counter()
            pool.map(_arithmetic, [CALIBRATION_LOOPS] * 2, chunksize=1)
            ratios.append(one / (time.perf_counter() - t0))
    return statistics.median(ratios)


def _tasks(plan: str, n: int, first: int = 0) -> list[Any]:
    from gcs.campaign.conditions import parse_vary
    from gcs.campaign.runner import load_plan
    from gcs.campaign.trial import TrialTask
    path, _ = load_plan(plan)
    spec = parse_vary(VARY)
    return [TrialTask(str(path), SEED, i, spec) for i in range(first, first + n)]


def _per_hour_per_core(plan: str, n: int) -> tuple[float, list[float]]:
    from gcs.campaign.trial import run_trial
    walls = []
    for task in _tasks(plan, n):
        t0 = time.perf_counter()
        record = run_trial(task)
        walls.append(time.perf_counter() - t0)
        assert record.outcome != "infrastructure", record.reason
    return 3600.0 / statistics.mean(walls), walls


def _trial_s(records: list[Any]) -> float:
    return round(sum(r.wall_s for r in records), 2)


def _share(wall: float, workers: int, records: list[Any]) -> float:
    inside = sum(r.wall_s for r in records)
    return round(100.0 * (workers * wall - inside) / inside, 1)


def _idle(wall: float, records: list[Any]) -> float:
    """Worker-seconds of a 2-worker run not spent inside a trial."""
    return 2 * wall - sum(r.wall_s for r in records)


def _timed_run(engine: Any, tasks: list[Any]) -> tuple[float, list[Any]]:
    records: list[Any] = []
    t0 = time.perf_counter()
    engine.run(tasks, records.append)
    wall = time.perf_counter() - t0
    assert len(records) == len(tasks)
    assert all(r.outcome != "infrastructure" for r in records), [r.reason for r in records]
    return wall, records


def run() -> dict[str, dict]:
    from gcs.campaign.local import LocalEngine
    from gcs.campaign.trial import run_trial

    run_trial(_tasks("smoke", 1, first=100)[0])  # warm-up: imports, the first flight
    smoke_rate, smoke_walls = _per_hour_per_core("smoke", SMOKE_TRIALS)
    bridge_rate, bridge_walls = _per_hour_per_core("bridge_inspection", BRIDGE_TRIALS)

    tasks = _tasks("smoke", ENGINE_TRIALS)
    one, one_records = _timed_run(LocalEngine(workers=1), tasks)
    local_two, local_records = _timed_run(LocalEngine(workers=2), tasks)
    ray_two, ray_records = _timed_run_on_ray(tasks)
    speedup = one / local_two
    ceiling = _two_process_speedup()
    # Ray's overhead: its engine share less the local engine's, both as a fraction of the
    # trials' own seconds in that run; the trials' wall time itself moves with the load on
    # the machine from run to run (the raw wall ratio is kept as wall_ratio_pct).
    overhead = _share(ray_two, 2, ray_records) - _share(local_two, 2, local_records)
    return {
        "campaign_smoke_trials_per_hour_per_core": {
            "value": round(smoke_rate), "unit": "trials/h/core", "target": None,
            "peer": None, "trial_wall_s": [round(w, 2) for w in smoke_walls]},
        "campaign_bridge_trials_per_hour_per_core": {
            "value": round(bridge_rate), "unit": "trials/h/core", "target": None,
            "peer": None, "trial_wall_s": [round(w, 2) for w in bridge_walls]},
        "campaign_two_workers_speedup": {
            "value": round(speedup, 2), "unit": "x", "target": 1.8, "peer": None,
            "trials": ENGINE_TRIALS, "one_worker_s": round(one, 2),
            "two_workers_s": round(local_two, 2), "cores": os.cpu_count(),
            "machine_two_process_speedup": round(ceiling, 2),
            "of_machine_pct": round(100.0 * speedup / ceiling),
            # The trials' own wall seconds, added up: more with 2 workers when the cores
            # slow each other (shared caches, memory, other work on the machine).
            "one_worker_trial_s_sum": _trial_s(one_records),
            "two_workers_trial_s_sum": _trial_s(local_records)},
        "campaign_ray_overhead_pct": {
            "value": round(overhead, 1), "unit": "%", "target": 5.0, "better": "lower",
            "peer": None, "trials": ENGINE_TRIALS, "workers": 2,
            "local_s": round(local_two, 2), "ray_s": round(ray_two, 2),
            "wall_ratio_pct": round(100.0 * (ray_two - local_two) / local_two, 1),
            "per_trial_ms": round(1000.0 * (_idle(ray_two, ray_records)
                                            - _idle(local_two, local_records)) / ENGINE_TRIALS),
            "local_trial_s_sum": _trial_s(local_records),
            "ray_trial_s_sum": _trial_s(ray_records),
            # Each engine's own share: worker-seconds not spent inside a trial (starting
            # workers, handing out tasks, the last round's idle worker), over the trials'.
            "local_engine_share_pct": _share(local_two, 2, local_records),
            "ray_engine_share_pct": _share(ray_two, 2, ray_records)},
    }


def _timed_run_on_ray(tasks: list[Any]) -> tuple[float, list[Any]]:
    """The ray engine's run on a Ray of this process's own, on loopback, started untimed."""
    from gcs.campaign.ray_engine import LOOPBACK_ENV, RayEngine
    os.environ[LOOPBACK_ENV] = "0"  # before ray is imported (gcs.campaign.ray_engine)
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray
    root = str(Path(__file__).resolve().parents[1])
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             logging_level=logging.WARNING, _node_ip_address="127.0.0.1",
             object_store_memory=200 * 2**20,
             runtime_env={"env_vars": {"PYTHONPATH": root}})
    try:
        return _timed_run(RayEngine(address="auto", workers=2), tasks)
    finally:
        ray.shutdown()


if __name__ == "__main__":
    import json
    print(json.dumps(run(), indent=2))
