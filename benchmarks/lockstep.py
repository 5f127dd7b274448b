"""Lockstep flat out: the bridge-inspection plan flown by the ground station against the
vehicle the plan describes, in one process on one simulated clock (``gcs.lockstep``).

- ``lockstep_bridge_inspection``: simulated seconds per wall second over the whole flight
  (from the start of the lockstep run to the summary; the plan loaded before), the median of
  three runs in a fresh process (target 60x, goal 100x).
- where the time goes: one more run with a timer around each part (the fused fast loop's
  compiled runs, and at its ticks the slow sensors, the estimator, the autopilot, the
  batteries, the vehicle's endpoint service at 100 Hz, the ground station's handling of what
  it receives); the rest is the ground station's timers, the sequencer and the event loop.
  The timers add a little.
- ``estimator_update_us``: the median cost of the estimator's work at a tick in that flight
  (the IMU sample, prediction and finish through their kernels, the slow sensors' updates).
"""

from __future__ import annotations

import json
import subprocess
import sys

FLY = r"""
import json, statistics, sys, time
import missions
from gcs import lockstep

plan = missions.load_ready("bridge_inspection")
config = lockstep.config_for_plan(plan, seed=0)
rates = []
for _ in range(3):
    t0 = time.perf_counter()
    summary = lockstep.fly_config(plan, config)
    wall = time.perf_counter() - t0
    assert summary.ok, summary.lines()
    rates.append(summary.time_s / wall)

# Where the time goes: a timer around each part.
from firmware_sim.autopilot.autopilot import Autopilot
from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.sensors.suite import SensorSuite
from firmware_sim.sitl.vehicle import Sitl
from firmware_sim.vehicle.sim import VehicleSim
from gcs.station import GroundStation

spent = {}
est_costs = []

def timed(cls, name, part, keep=None):
    inner = getattr(cls, name)
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            dt = time.perf_counter() - t0
            spent[part] = spent.get(part, 0.0) + dt
            if keep is not None:
                keep.append(dt)
    setattr(cls, name, wrapper)

timed(ClosedLoop, "_run", "fused fast loop (compiled: IMU, estimator, inner loops, physics)")
timed(SensorSuite, "sample_slow", "slow sensors (Python, when due)")
timed(ClosedLoop, "_estimate", "estimator at ticks (Python and its kernels)", est_costs)
timed(Autopilot, "tick", "autopilot: 50 Hz outer layer and bookkeeping")
timed(VehicleSim, "discharge", "batteries (50 Hz)")
timed(Sitl, "service_links", "vehicle endpoints (100 Hz)")
timed(GroundStation, "_on_data", "ground station receiving")
t0 = time.perf_counter()
summary = lockstep.fly_config(plan, config)
wall = time.perf_counter() - t0
share = {k: round(100.0 * v / wall, 1) for k, v in spent.items()}
share["the rest: step glue, ground station timers, sequencer, event loop"] = round(
    100.0 - sum(share.values()), 1)
print(json.dumps({"speedup": statistics.median(rates), "runs": [round(r, 1) for r in rates],
                  "sim_s": summary.time_s, "share_pct": share,
                  "estimator_us": statistics.median(est_costs) * 1e6}))
"""


def run() -> dict[str, dict]:
    out = subprocess.run([sys.executable, "-c", FLY], capture_output=True, text=True,
                         check=True, timeout=900)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    return {
        "lockstep_bridge_inspection": {
            "value": round(r["speedup"], 1), "unit": "x real time", "target": 60.0,
            "goal": 100.0, "peer": None, "runs": r["runs"], "simulated_s": r["sim_s"],
            "where_the_time_goes_pct": r["share_pct"]},
        "estimator_update_us": {"value": round(r["estimator_us"], 1), "unit": "us",
                                "target": 30.0, "peer": None},
    }
