"""The whole SITL: physics, sensors, estimator, autopilot and telemetry on all three endpoints
at their default rates, sending UDP to sinks on loopback.

- flat out: simulated seconds per wall second over 60 s of simulated time after a warm-up,
  measured in a fresh process (target 80x);
- at real time: a SITL subprocess (``amphib-sitl`` as ``python -m firmware_sim``, what a user
  runs) for 20 wall seconds after start-up; its CPU time over that window from /proc (target at
  most 3 % of a core) and its resident memory, VmRSS of /proc/<pid>/status at the end of the
  window (target 80 MB), with its peak (VmHWM) and which compiled physics it mapped (the AOT
  extension, or numba's JIT and LLVM).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from firmware_sim.testing import SitlProcess
from firmware_sim.vehicle import kernels

FLAT_OUT = r"""
import json, socket, time
from firmware_sim.sitl.vehicle import SitlConfig, build_sitl
from firmware_sim.sitl.udp import Address
sinks = {l: socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for l in ("2g4", "40m", "wired")}
for s in sinks.values():
    s.bind(("127.0.0.1", 0))
sitl = build_sitl(SitlConfig(outs={l: Address("127.0.0.1", s.getsockname()[1])
                             for l, s in sinks.items()}))
while sitl.time_s < 2.0:
    sitl.advance()
t0 = time.perf_counter()
start = sitl.time_s
i = 0
while sitl.time_s < start + 60.0 - 1e-9:
    sitl.advance()  # the steps to the next link service, fused, and the service
    i += 1
    if i % 100 == 0:
        for s in sinks.values():
            s.setblocking(False)
            try:
                while s.recv(65535):
                    pass
            except BlockingIOError:
                pass
wall = time.perf_counter() - t0
steps = round((sitl.time_s - start) * 400)
from firmware_sim.vehicle import kernels
physics = "aot" if kernels.aot_module() is not None else "jit"
print(json.dumps({"speedup": (sitl.time_s - start) / wall, "step_us": wall / steps * 1e6,
                  "physics": physics}))
"""


def _flat_out() -> dict:
    out = subprocess.run([sys.executable, "-c", FLAT_OUT], capture_output=True, text=True,
                         check=True, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _proc_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks  # utime + stime


def _proc_status_mb(pid: int, field: str = "VmRSS") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _proc_physics(pid: int) -> str:
    """"aot" if the process maps the AOT extension of the current sources, "jit" if it maps
    numba's LLVM, else "?"."""
    maps = Path(f"/proc/{pid}/maps").read_text()
    if kernels.aot_module_name() in maps:
        return "aot"
    return "jit" if "libllvmlite" in maps else "?"


def _real_time(tmp: Path) -> dict:
    with SitlProcess(tmp, speedup=1.0) as sitl:
        assert sitl.proc is not None
        pid = sitl.proc.pid
        time.sleep(3.0)  # past start-up
        c0, w0 = _proc_cpu_s(pid), time.monotonic()
        time.sleep(20.0)
        cpu = (_proc_cpu_s(pid) - c0) / (time.monotonic() - w0)
        return {"cpu_pct": 100.0 * cpu, "rss_mb": _proc_status_mb(pid),
                "peak_mb": _proc_status_mb(pid, "VmHWM"), "physics": _proc_physics(pid)}


def run() -> dict[str, dict]:
    import tempfile

    flat = _flat_out()
    with tempfile.TemporaryDirectory() as tmp:
        real = _real_time(Path(tmp))
    return {
        "sitl_speedup_flat_out": {"value": round(flat["speedup"], 1), "unit": "x real time",
                                  "target": 80.0, "goal": 100.0, "peer": None,
                                  "step_us": round(flat["step_us"], 1),
                                  "physics": flat["physics"]},
        "sitl_cpu_at_real_time": {"value": round(real["cpu_pct"], 1), "unit": "% of a core",
                                  "target": 3.0, "peer": None},
        "sitl_rss_at_real_time": {"value": round(real["rss_mb"], 1), "unit": "MB",
                                  "target": 80.0, "peer": None,
                                  "peak_mb": round(real["peak_mb"], 1),
                                  "physics": real["physics"]},
    }
