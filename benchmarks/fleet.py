"""A fleet in one process: ``amphib-sitl --fleet 50`` at real time, every vehicle's telemetry at
the default rates on all three links to UDP sinks on loopback (its instances' ground ports,
bound and drained by this process), its zenoh plane on.

After start-up, for ``WINDOW_S`` wall seconds: the process's CPU time over that window from
/proc (% of one core: the fleet runs on one thread), its resident memory at the end (VmRSS,
target 600 MB) with its peak, and its lag reports ("SITL slow: ..." in its log, target none),
with the slowest speedup they name. The datagrams the sinks received say that every vehicle
was heard.

What real time needs, apart from what the machine has left over: the same fleet flat out in
a fresh process (``run_fleet`` at speedup max, sinks as above), its CPU time (``process_time``)
per simulated second over 10 simulated seconds after 2 of warm-up, as % of a core. Above 100 %
one thread cannot keep it at real time however idle the machine is; the CPU measured at real
time is what the process got, which a busy machine (a CI run beside it) holds down.
"""

from __future__ import annotations

import re
import selectors
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from benchmarks.sitl import _proc_cpu_s, _proc_physics, _proc_status_mb
from firmware_sim.sitl import ready_file
from firmware_sim.testing import free_instances
from protocols.vocabulary import LINKS, ground_port

N = 50
WINDOW_S = 30.0
SETTLE_S = 5.0  # past start-up (the first GPS fix, the estimator's settling)
SLOW = re.compile(r"SITL slow: ([0-9.]+)x of")


class _Sinks:
    """The ground ports of ``instances``, bound and drained on a thread: what a ground
    station listening there would cost the vehicles (nothing queues, nothing is refused)."""

    def __init__(self, instances: range) -> None:
        self.socks = {}
        for instance in instances:
            for link in LINKS:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.bind(("127.0.0.1", ground_port(link, instance)))
                s.setblocking(False)
                self.socks[s] = (instance, link)
        self.heard: dict[tuple[int, str], int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._drain, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        sel = selectors.DefaultSelector()
        for s in self.socks:
            sel.register(s, selectors.EVENT_READ)
        while not self._stop.is_set():
            for key, _ in sel.select(0.2):
                sock = key.fileobj
                assert isinstance(sock, socket.socket)
                try:
                    while True:
                        sock.recv(65535)
                        where = self.socks[sock]
                        self.heard[where] = self.heard.get(where, 0) + 1
                except BlockingIOError:
                    pass
        sel.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        for s in self.socks:
            s.close()


NEEDED = r"""
import json, sys, time
from firmware_sim.sitl.fleet import build_fleet
from firmware_sim.sitl.vehicle import SitlConfig
first, n = int(sys.argv[1]), int(sys.argv[2])
sitls = build_fleet(SitlConfig(instance=first, sysid=1 + first, speedup=float("inf")), n)
while sitls[0].time_s < 2.0:
    for s in sitls:
        s.advance()
c0, w0, t0 = time.process_time(), time.perf_counter(), sitls[0].time_s
while sitls[0].time_s < t0 + 10.0 - 1e-9:
    for s in sitls:
        s.advance()
cpu, wall, sim = time.process_time() - c0, time.perf_counter() - w0, sitls[0].time_s - t0
for s in sitls:
    s.close()
print(json.dumps({"cpu_per_sim_s": cpu / sim, "wall_per_sim_s": wall / sim}))
"""


def _needed() -> dict:
    import json

    first = free_instances(N)
    sinks = _Sinks(range(first, first + N))
    try:
        out = subprocess.run([sys.executable, "-c", NEEDED, str(first), str(N)],
                             capture_output=True, text=True, check=True, timeout=600)
    finally:
        sinks.close()
    result: dict = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def _fleet(tmp: Path) -> dict:
    first = free_instances(N)
    sinks = _Sinks(range(first, first + N))
    ready = tmp / "ready.json"
    lines: list[str] = []
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim", "--fleet", str(N),
                             "--instance", str(first), "--speedup", "1",
                             "--state-dir", str(tmp / "state"), "--ready-file", str(ready)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    reader = threading.Thread(target=lambda: lines.extend(ln.rstrip() for ln in proc.stderr),
                              daemon=True)
    reader.start()
    try:
        t_start = time.monotonic()
        while ready_file.read(ready) is None:
            if proc.poll() is not None or time.monotonic() - t_start > 120.0:
                raise RuntimeError("the fleet did not start: " + " | ".join(lines))
            time.sleep(0.05)
        start_s = time.monotonic() - t_start
        time.sleep(SETTLE_S)
        settled = len(lines)
        c0, w0 = _proc_cpu_s(proc.pid), time.monotonic()
        time.sleep(WINDOW_S)
        cpu = (_proc_cpu_s(proc.pid) - c0) / (time.monotonic() - w0)
        rss, peak = _proc_status_mb(proc.pid), _proc_status_mb(proc.pid, "VmHWM")
        physics = _proc_physics(proc.pid)
    finally:
        proc.terminate()
        proc.wait(30.0)
        reader.join(10.0)
        sinks.close()
    slow = [float(m.group(1)) for ln in lines[settled:] if (m := SLOW.search(ln))]
    vehicles_heard = len({i for (i, _link), n in sinks.heard.items() if n})
    return {"cpu_pct": 100.0 * cpu, "rss_mb": rss, "peak_mb": peak, "physics": physics,
            "lag_reports": len(slow), "slowest": min(slow) if slow else None,
            "start_s": start_s, "heard": vehicles_heard,
            "links_heard": sum(1 for n in sinks.heard.values() if n)}


def run() -> dict[str, dict]:
    needed = _needed()
    with tempfile.TemporaryDirectory() as tmp:
        r = _fleet(Path(tmp))
    common = {"vehicles": N, "window_s": WINDOW_S, "vehicles_heard": r["heard"],
              "links_heard": r["links_heard"], "start_s": round(r["start_s"], 1)}
    return {
        "fleet50_cpu_needed_for_real_time": {
            "value": round(100.0 * needed["cpu_per_sim_s"], 1), "unit": "% of a core",
            "target": 95.0, "peer": None, "vehicles": N,
            "per_vehicle_pct": round(100.0 * needed["cpu_per_sim_s"] / N, 2),
            "flat_out_speedup": round(1.0 / needed["wall_per_sim_s"], 2)},
        "fleet50_cpu_at_real_time": {"value": round(r["cpu_pct"], 1), "unit": "% of a core",
                                     "target": None, "peer": None, **common},
        "fleet50_rss_at_real_time": {"value": round(r["rss_mb"], 1), "unit": "MB",
                                     "target": 600.0, "peer": None,
                                     "peak_mb": round(r["peak_mb"], 1),
                                     "physics": r["physics"]},
        "fleet50_lag_reports": {"value": r["lag_reports"], "unit": "reports",
                                "target": 0, "peer": None, "better": "lower",
                                "slowest_speedup": r["slowest"]},
    }
