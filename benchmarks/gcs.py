"""The ground station against MAVProxy, side by side in one run (issue 6, "Speed").

1. Mission upload and download of 200 items over the SITL's ``2g4`` link (through the 2.4 GHz
   link model) at 0 % and 20 % loss: ``gcs.GroundStation`` (``Vehicle.upload_mission(verify=
   False)``, ``download_mission()``) against MAVProxy's ``wp load FILE`` and ``wp list`` on the
   same SITL and the same link, one after the other. The loss is a ``degrade`` fault
   (``loss_probability`` 0.2, both directions: every datagram each way is dropped with
   probability 0.2) injected through the SITL's zenoh fault queryable. The SITL runs at
   ``SPEEDUP`` (10x): at real time a 200-item upload at 20 % loss takes about two minutes
   (ours once: 124 s; the vehicle re-requests a lost item after 1 s, as ArduPilot does, and
   the SITL's round trip is about 27 ms) and MAVProxy's download longer still, which does not
   fit a benchmark run. The speed-up scales the vehicle's timers and its link service for
   both ground stations alike; ours runs its own timers on the vehicle's clock as it does
   against any sped-up SITL (docs/time.md: its retries count simulated seconds), MAVProxy
   its in wall time (2 s before it re-requests), as a user sees them side by side. Each
   trial uploads a different mission (altitudes differ).

   - Times: wall seconds from the call (ours) or from writing the command to MAVProxy's stdin
     to: ours, the call returning (the vehicle's MISSION_ACK received; all items received);
     MAVProxy, its "Sent all 200 waypoints" line (it prints it when it sends the last item,
     before the ACK: a little in its favour) and its 200th printed item of ``wp list``.
     Medians over the trials that succeeded.
   - Success: an upload succeeded when the vehicle holds exactly the mission sent (its
     ``mission.json`` in the state directory, checked for both ground stations alike, within
     2 s); a download when the items received are exactly the vehicle's.
   - MAVProxy trials that do not finish within their cap count as failed; if none of them
     finished, its time is reported as the cap, flagged ``peer_censored`` (a lower bound: the
     ratio is then an upper bound), with ``peer_projected_s`` from ``wp status`` (items held
     at the cap, extrapolated).
   - Targets (issue 6): download <= 0.3x MAVProxy's time at 20 % loss, upload <= 0.7x, and
     every trial succeeds. Trials (``TRIALS``), to keep the module near 5 minutes on 2 cores:
     ours 3 uploads + 3 downloads at 0 % and 20 + 20 at 20 % (the target's count); MAVProxy
     3 + 3 at 0 % and 3 + 1 at 20 % (its download at 20 % takes about 3 minutes even at
     10x: it waits 2 s before re-requesting a lost item; capped at 60 s).
     ``GCS_BENCH_FULL=1`` runs 20 of each for both (about an hour).

2. Link-loss detection: a SITL at real time streaming on ``2g4`` through a relay in this process
   (forwarding both ways on loopback); the relay stops forwarding at a random instant, and the
   detection time is from the last datagram it forwarded to the ground station's
   ``on_link_change(sysid, "2g4", False)`` callback. Median over ``CUTS`` cuts (target 1.5 s).
   MAVProxy's 5 s is its documented default, not measured here: peer None.

3. Telemetry of 50 vehicles in one ground station: 6 s of real frames recorded from one SITL's
   ``2g4``, ``40m`` and ``wired`` ground ports at its default rates, decoded, and re-encoded per
   vehicle (a MAVLink encoder per vehicle and link, ``srcSystem`` = 1..50, sequence numbers
   counting), each vehicle's timeline shifted by i/50 s; a separate process replays them to a
   ``GroundStation`` listening on three ``udpin`` links in a process of its own. That process's
   CPU time (``time.process_time``) over 10 s after 2 s of warm-up, as % of a core (target
   < 50 %), and the number of vehicles it discovered (target 50). If the replay fell behind
   (a loaded machine), the CPU figure is scaled up to the rate offered, never down.
"""

from __future__ import annotations

import asyncio
import json
import math
import multiprocessing as mp
import os
import random
import re
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, cast

ITEMS = 200
LOSS = 0.2
SPEEDUP = 10.0
FULL = os.environ.get("GCS_BENCH_FULL") == "1"
# (ground station, loss, operation) -> trials
TRIALS: dict[tuple[str, float, str], int] = {
    (who, loss, op): 20 if FULL else n
    for (who, loss), (n_up, n_down) in {("ours", 0.0): (3, 3), ("ours", LOSS): (20, 20),
                                        ("mavproxy", 0.0): (3, 3),
                                        ("mavproxy", LOSS): (3, 1)}.items()
    for op, n in (("upload", n_up), ("download", n_down))
}
MAVPROXY_CAP_S = {"upload": 30.0, "download": 300.0 if FULL else 60.0}
OURS_CAP_S = 120.0
UPLOAD_TARGET_RATIO = 0.7
DOWNLOAD_TARGET_RATIO = 0.3
LINK_LOSS_TARGET_S = 1.5
CUTS = 5
VEHICLES = 50
RECORD_S = 6.0
WARMUP_S = 2.0
MEASURE_S = 10.0
CPU_TARGET_PCT = 50.0
SEED = 6
_ITEM_LINE = re.compile(r"^(\d+) (\d+) (-?\d+\.\d+) (-?\d+\.\d+) (-?\d+\.\d+) p1=")


# -- missions ----------------------------------------------------------------------------------

def _mission(alt_m: float) -> list[Any]:
    """200 items: home, takeoff, a 14 x 14 lawnmower of waypoints 5 m apart, land."""
    from protocols.base import mavlink as m
    from protocols.mission import MissionItem
    from world.geo import DEFAULT_HOME

    home = DEFAULT_HOME

    def at(seq: int, command: int, north: float, east: float, z: float, frame: int
           ) -> MissionItem:
        lat, lon, _ = home.ned_to_geodetic(north, east, 0.0)
        return MissionItem(seq, frame, command, x=round(lat * 1e7), y=round(lon * 1e7), z=z)

    rel = m.MAV_FRAME_GLOBAL_RELATIVE_ALT
    items = [at(0, m.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, home.alt_m, m.MAV_FRAME_GLOBAL),
             at(1, m.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, alt_m, rel)]
    for k in range(ITEMS - 3):
        row, col = divmod(k, 14)
        east = 5.0 * (col if row % 2 == 0 else 13 - col)
        items.append(at(2 + k, m.MAV_CMD_NAV_WAYPOINT, 5.0 * (row + 1), east, alt_m, rel))
    items.append(at(ITEMS - 1, m.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0, rel))
    return items


def _same(held: Sequence[Any], sent: Sequence[Any]) -> bool:
    """The same mission, to what a QGC WPL file carries (MAVProxy's path: 1e-7 degrees)."""
    if len(held) != len(sent):
        return False
    for a, b in zip(held, sent, strict=True):
        if (a.seq, a.command, a.frame) != (b.seq, b.command, b.frame):
            return False
        if abs(a.x - b.x) > 1 or abs(a.y - b.y) > 1 or not math.isclose(a.z, b.z, abs_tol=1e-3):
            return False
        for p in ("param1", "param2", "param3", "param4"):
            u, v = getattr(a, p), getattr(b, p)
            if not (math.isclose(u, v, abs_tol=1e-4) or (math.isnan(u) and math.isnan(v))):
                return False
    return True


def _held(state_dir: Path) -> list[Any]:
    """The mission the SITL holds, from its state directory."""
    from protocols.mission import MissionItem

    try:
        rows = json.loads((state_dir / "mission.json").read_text())["data"]
    except (OSError, ValueError, KeyError):
        return []
    return [MissionItem(**row) for row in rows]


def _holds(state_dir: Path, items: Sequence[Any], wait_s: float = 2.0) -> bool:
    deadline = time.monotonic() + wait_s
    while True:
        if _same(_held(state_dir), items):
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)


@dataclass
class _Case:
    times: list[float] = field(default_factory=list)  # of the trials that succeeded
    trials: int = 0
    censored_at: float | None = None
    projected_s: float | None = None
    errors: list[str] = field(default_factory=list)

    @property
    def successes(self) -> int:
        return len(self.times)

    def median(self) -> float | None:
        return statistics.median(self.times) if self.times else None


Cases = dict[tuple[str, float], _Case]  # (operation, loss)


class _Altitudes:
    def __init__(self) -> None:
        self.n = 0

    def next(self) -> float:
        self.n += 1
        return 10.0 + 0.25 * self.n


def _set_loss(fault: Any, loss: float) -> None:
    fault.clear("2g4")
    if loss > 0.0:
        fault.inject("2g4", {"kind": "degrade", "direction": "both", "loss_probability": loss})


# -- ours --------------------------------------------------------------------------------------

def _abandon(gs: Any, vehicle: Any) -> None:
    """After our cap cancelled the await, end the client's operation too (cancelling the await
    leaves the mission client busy), telling the vehicle as the spec says."""
    for msg in vehicle.mission.cancel(gs.now()):
        gs.send(msg, sysid=vehicle.sysid)


async def _ours_missions(port: int, state_dir: Path, fault: Any, alts: _Altitudes) -> Cases:
    from gcs.errors import GcsError
    from gcs.station import GroundStation
    from protocols.base import LocalProtocolError

    cases: Cases = {}
    async with GroundStation({"2g4": f"udpin:127.0.0.1:{port}"}) as gs:
        vehicle = await gs.wait_vehicle(timeout_s=30.0)
        await asyncio.sleep(1.5)  # a round trip measured
        for loss in (0.0, LOSS):
            _set_loss(fault, loss)
            up, down = cases.setdefault(("upload", loss), _Case()), \
                cases.setdefault(("download", loss), _Case())
            for trial in range(max(TRIALS[("ours", loss, "upload")],
                                   TRIALS[("ours", loss, "download")])):
                if trial < TRIALS[("ours", loss, "upload")]:
                    up.trials += 1
                    items = _mission(alts.next())
                    t0 = time.monotonic()
                    try:
                        await asyncio.wait_for(vehicle.upload_mission(items, verify=False),
                                               OURS_CAP_S)
                        dt = time.monotonic() - t0
                        if _holds(state_dir, items):
                            up.times.append(dt)
                        else:
                            up.errors.append("the vehicle does not hold the mission sent")
                    except (TimeoutError, GcsError, LocalProtocolError) as exc:
                        up.errors.append(str(exc) or f"no result within {OURS_CAP_S:g} s")
                        _abandon(gs, vehicle)
                if trial < TRIALS[("ours", loss, "download")]:
                    held = _held(state_dir)
                    down.trials += 1
                    t0 = time.monotonic()
                    try:
                        got = await asyncio.wait_for(vehicle.download_mission(), OURS_CAP_S)
                        dt = time.monotonic() - t0
                        if _same(got, held):
                            down.times.append(dt)
                        else:
                            down.errors.append("the items differ from the vehicle's")
                    except (TimeoutError, GcsError, LocalProtocolError) as exc:
                        down.errors.append(str(exc) or f"no result within {OURS_CAP_S:g} s")
                        _abandon(gs, vehicle)
                await asyncio.sleep(0.2)
    _set_loss(fault, 0.0)
    return cases


# -- MAVProxy ----------------------------------------------------------------------------------

class _MavProxy:
    """MAVProxy driven through its command prompt on a stdin pipe (as tests/test_sitl_interop.py
    does), its stdout read on a thread with each line's arrival time."""

    def __init__(self, port: int, cwd: Path) -> None:
        exe = Path(sys.executable).with_name("mavproxy.py")
        self.proc = subprocess.Popen(
            [str(exe), f"--master=udpin:127.0.0.1:{port}", "--no-state", "--streamrate=-1"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            cwd=cwd, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        self.lines: list[tuple[float, str]] = []
        assert self.proc.stdout is not None
        self._thread = threading.Thread(target=self._read, args=(self.proc.stdout,),
                                        daemon=True)
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            self.lines.append((time.monotonic(), line.rstrip()))

    def say(self, line: str) -> float:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return time.monotonic()

    def wait(self, match: Callable[[str], bool], start: int, timeout_s: float
             ) -> tuple[float, int] | None:
        """The arrival time and index of the first line from ``start`` that matches."""
        deadline = time.monotonic() + timeout_s
        i = start
        while time.monotonic() < deadline:
            while i < len(self.lines):
                if match(self.lines[i][1]):
                    return self.lines[i][0], i
                i += 1
            time.sleep(0.005)
        return None

    def close(self) -> None:
        try:
            self.say("exit")
            assert self.proc.stdin is not None
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        if self.proc.stdout is not None:
            self.proc.stdout.close()


def _mavproxy_items(lines: Sequence[str]) -> list[Any]:
    from protocols.mission import MissionItem

    out = []
    for seq, line in enumerate(lines):
        m = _ITEM_LINE.match(line)
        assert m is not None
        command, frame = int(m.group(1)), int(m.group(2))
        out.append(MissionItem(seq, frame, command, x=round(float(m.group(3)) * 1e7),
                               y=round(float(m.group(4)) * 1e7), z=float(m.group(5))))
    return out


def _mavproxy_upload(mav: _MavProxy, items: Sequence[Any], path: Path, state_dir: Path,
                     case: _Case) -> None:
    from missions import dumps_wpl

    path.write_text(dumps_wpl(items))
    case.trials += 1
    n = len(mav.lines)
    t0 = mav.say(f"wp load {path.name}")
    done = mav.wait(lambda s: f"Sent all {ITEMS} waypoints" in s, n, MAVPROXY_CAP_S["upload"])
    if done is not None and _holds(state_dir, items):
        case.times.append(done[0] - t0)
    elif done is not None:
        case.errors.append("printed 'Sent all' but the vehicle does not hold it")
    else:
        case.errors.append(f"no 'Sent all' within {MAVPROXY_CAP_S['upload']:g} s")
        if not case.times:
            case.censored_at = MAVPROXY_CAP_S["upload"]


def _mavproxy_download(mav: _MavProxy, state_dir: Path, case: _Case) -> None:
    held = _held(state_dir)
    case.trials += 1
    n = len(mav.lines)
    t0 = mav.say("wp list")
    count = [0]

    def item_line(s: str) -> bool:
        if _ITEM_LINE.match(s):
            count[0] += 1
        return count[0] >= ITEMS

    done = mav.wait(item_line, n, MAVPROXY_CAP_S["download"])
    if done is not None:
        got = [s for _, s in mav.lines[n:done[1] + 1] if _ITEM_LINE.match(s)]
        if _same(_mavproxy_items(got[-ITEMS:]), held):
            case.times.append(done[0] - t0)
        else:
            case.errors.append("the items differ from the vehicle's")
        return
    case.errors.append(f"not all {ITEMS} items within {MAVPROXY_CAP_S['download']:g} s")
    if not case.times:
        case.censored_at = MAVPROXY_CAP_S["download"]
    n = len(mav.lines)
    mav.say("wp status")  # "Have N of 200 waypoints": extrapolate from the share held
    have = mav.wait(lambda s: re.search(r"Have \d+ of \d+", s) is not None, n, 5.0)
    if have is not None:
        m = re.search(r"Have (\d+) of (\d+)", mav.lines[have[1]][1])
        if m and int(m.group(1)) > 0:
            case.projected_s = MAVPROXY_CAP_S["download"] * int(m.group(2)) / int(m.group(1))


def _mavproxy_missions(port: int, state_dir: Path, work: Path, fault: Any,
                       alts: _Altitudes) -> Cases:
    cases: Cases = {}
    mav = _MavProxy(port, work)
    try:
        if mav.wait(lambda s: "Detected vehicle" in s, 0, 60.0) is None:
            raise RuntimeError(f"MAVProxy never saw the vehicle: {mav.lines[-10:]}")
        time.sleep(3.0)  # its start-up requests (parameters, home) done
        for loss in (0.0, LOSS):
            _set_loss(fault, loss)
            up, down = cases.setdefault(("upload", loss), _Case()), \
                cases.setdefault(("download", loss), _Case())
            n_up, n_down = TRIALS[("mavproxy", loss, "upload")], \
                TRIALS[("mavproxy", loss, "download")]
            for trial in range(max(n_up, n_down)):
                if trial < n_up:
                    _mavproxy_upload(mav, _mission(alts.next()), work / f"m{trial}.waypoints",
                                     state_dir, up)
                    time.sleep(0.5)
                if trial < n_down:
                    _mavproxy_download(mav, state_dir, down)
                    time.sleep(0.5)
    finally:
        mav.close()
        _set_loss(fault, 0.0)
    return cases


# -- link-loss detection -------------------------------------------------------------------------

class _Side(asyncio.DatagramProtocol):
    def __init__(self, on_data: Callable[[bytes, tuple[str, int]], None]) -> None:
        self.on_data = on_data
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.on_data(data, addr)

    def error_received(self, exc: Exception) -> None:
        pass


class _CutRelay:
    """Vehicle <-> ground on loopback; ``forwarding`` False drops everything both ways."""

    def __init__(self) -> None:
        self.forwarding = True
        self.last_forward = -math.inf
        self.vehicle_addr: tuple[str, int] | None = None
        self.ground_addr: tuple[str, int] | None = None
        self.vehicle_side: _Side | None = None
        self.ground_side: _Side | None = None

    async def open(self, vehicle_port: int, ground_port: int) -> None:
        loop = asyncio.get_running_loop()
        self.ground_addr = ("127.0.0.1", ground_port)
        _, self.vehicle_side = await loop.create_datagram_endpoint(
            lambda: _Side(self._from_vehicle), local_addr=("127.0.0.1", vehicle_port))
        _, self.ground_side = await loop.create_datagram_endpoint(
            lambda: _Side(self._from_ground), local_addr=("127.0.0.1", 0))

    def _from_vehicle(self, data: bytes, addr: tuple[str, int]) -> None:
        self.vehicle_addr = addr
        if self.forwarding and self.ground_side is not None and \
                self.ground_side.transport is not None:
            self.ground_side.transport.sendto(data, self.ground_addr)
            self.last_forward = time.monotonic()

    def _from_ground(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.forwarding and self.vehicle_addr is not None and \
                self.vehicle_side is not None and self.vehicle_side.transport is not None:
            self.vehicle_side.transport.sendto(data, self.vehicle_addr)

    def close(self) -> None:
        for side in (self.vehicle_side, self.ground_side):
            if side is not None and side.transport is not None:
                side.transport.close()


async def _link_loss(vehicle_port: int) -> list[float]:
    from gcs.station import GroundStation

    rng = random.Random(SEED)
    events: list[tuple[float, bool]] = []
    gs = GroundStation({"2g4": "udpin:127.0.0.1:0"})
    await gs.start()
    relay = _CutRelay()
    try:
        local = gs.links["2g4"].transport.local
        assert local is not None
        await relay.open(vehicle_port, local[1])
        gs.on_link_change(lambda sysid, link, up: events.append((time.monotonic(), up)))
        await gs.wait_vehicle(timeout_s=30.0)
        await asyncio.sleep(2.0)
        out = []
        for _ in range(CUTS):
            await asyncio.sleep(rng.uniform(0.3, 1.0))
            relay.forwarding = False
            t_last = relay.last_forward
            deadline = time.monotonic() + 10.0
            while not any(not up and t > t_last for t, up in events) and \
                    time.monotonic() < deadline:
                await asyncio.sleep(0.005)
            downs = [t for t, up in events if not up and t > t_last]
            if downs:
                out.append(downs[0] - t_last)
            relay.forwarding = True
            n = len(events)
            deadline = time.monotonic() + 10.0
            while not any(up for _, up in events[n:]) and time.monotonic() < deadline:
                await asyncio.sleep(0.02)
            await asyncio.sleep(0.5)
        return out
    finally:
        await gs.close()
        relay.close()


# -- telemetry of 50 vehicles ------------------------------------------------------------------

Recording = list[tuple[float, str, bytes]]


def _record(ports: dict[str, int], seconds: float) -> Recording:
    """Every datagram the SITL sends to its ground ports for ``seconds``."""
    socks = {}
    try:
        for link, port in ports.items():
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", port))
            socks[s] = link
        out: Recording = []
        t0 = time.monotonic()
        while (left := t0 + seconds - time.monotonic()) > 0:
            ready, _, _ = select.select(list(socks), [], [], left)
            for s in ready:
                out.append((time.monotonic() - t0, socks[s], s.recv(65535)))
        return out
    finally:
        for s in socks:
            s.close()


def _gs_process(conn: Any) -> None:  # in a spawned process
    from gcs.station import GroundStation

    async def main() -> None:
        gs = GroundStation({"2g4": "udpin:127.0.0.1:0", "40m": "udpin:127.0.0.1:0",
                            "wired": "udpin:127.0.0.1:0"})
        await gs.start()
        try:
            ports = {}
            for name, lk in gs.links.items():
                assert lk.transport.local is not None
                ports[name] = lk.transport.local[1]
            conn.send(ports)
            deadline = time.monotonic() + 60.0
            while not gs.vehicles and time.monotonic() < deadline:
                await asyncio.sleep(0.01)
            await asyncio.sleep(WARMUP_S)
            received0 = sum(lk.monitor.received for lk in gs.links.values())
            c0, w0 = time.process_time(), time.monotonic()
            await asyncio.sleep(MEASURE_S)
            cpu, wall = time.process_time() - c0, time.monotonic() - w0
            received = sum(lk.monitor.received for lk in gs.links.values()) - received0
            conn.send({"cpu_pct": 100.0 * cpu / wall, "vehicles": len(gs.vehicles),
                       "messages_per_s": received / wall})
        finally:
            await gs.close()

    asyncio.run(main())


def _replay_process(recording: Recording, ports: dict[str, int], vehicles: int,
                    duration_s: float, conn: Any) -> None:  # in a spawned process
    from protocols.base import mavlink

    parsers = {link: mavlink.MAVLink(None) for link in ports}
    for p in parsers.values():
        p.robust_parsing = True
    decoded = []
    for t, link, data in recording:
        for msg in parsers[link].parse_buffer(data) or []:
            if msg.get_type() != "BAD_DATA":
                decoded.append((t, link, msg))
    span = RECORD_S
    schedule: list[tuple[float, str, bytes]] = []
    for i in range(1, vehicles + 1):
        encoders = {link: mavlink.MAVLink(None, srcSystem=i, srcComponent=1) for link in ports}
        offset = (i - 1) / vehicles
        for lap in range(int(duration_s / span) + 2):
            for t, link, msg in decoded:
                at = offset + lap * span + t
                if at > duration_s:
                    continue
                enc = encoders[link]
                schedule.append((at, link, bytes(msg.pack(enc))))
                enc.seq = (enc.seq + 1) % 256
    schedule.sort(key=lambda e: e[0])
    socks = {link: socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for link in ports}
    dest = {link: ("127.0.0.1", port) for link, port in ports.items()}
    conn.send(len(schedule) / duration_s)
    t0 = time.monotonic()
    k = 0
    while k < len(schedule):
        now = time.monotonic() - t0
        while k < len(schedule) and schedule[k][0] <= now:
            _, link, frame = schedule[k]
            socks[link].sendto(frame, dest[link])
            k += 1
        if k < len(schedule):
            time.sleep(max(0.0, min(0.002, schedule[k][0] - (time.monotonic() - t0))))
    for s in socks.values():
        s.close()


def _fleet(recording: Recording) -> dict[str, float]:
    ctx = mp.get_context("spawn")
    gs_conn, gs_child = ctx.Pipe()
    gs = ctx.Process(target=_gs_process, args=(gs_child,), daemon=True)
    gs.start()
    replayer = None
    try:
        if not gs_conn.poll(60.0):
            raise RuntimeError("the ground station process did not start")
        ports = gs_conn.recv()
        rp_conn, rp_child = ctx.Pipe()
        duration = WARMUP_S + MEASURE_S + 4.0
        replayer = ctx.Process(target=_replay_process,
                               args=(recording, ports, VEHICLES, duration, rp_child),
                               daemon=True)
        replayer.start()
        if not rp_conn.poll(120.0):
            raise RuntimeError("the replay process did not start")
        offered = rp_conn.recv()
        if not gs_conn.poll(duration + 60.0):
            raise RuntimeError("the ground station process did not report")
        result: dict[str, float] = gs_conn.recv()
        result["offered_messages_per_s"] = offered
        return result
    finally:
        for proc in (replayer, gs):
            if proc is not None:
                proc.join(10)
                if proc.is_alive():
                    proc.terminate()
                    proc.join(5)


# -- the entries -------------------------------------------------------------------------------

def _round(v: float | None, n: int = 3) -> float | None:
    return None if v is None else round(v, n)


def _mission_entries(ours: Cases, theirs: Cases) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for op, ratio in (("upload", UPLOAD_TARGET_RATIO), ("download", DOWNLOAD_TARGET_RATIO)):
        for loss in (0.0, LOSS):
            a, b = ours[(op, loss)], theirs[(op, loss)]
            peer = b.median()
            censored = peer is None and b.censored_at is not None
            if censored:
                peer = b.censored_at
            value = a.median()
            pct = round(loss * 100)
            entry: dict[str, Any] = {
                "value": _round(value), "unit": "s", "better": "lower",
                "target": _round(ratio * peer) if loss > 0 and peer is not None else None,
                "peer": _round(peer),
                "target_ratio": ratio if loss > 0 else None,
                "trials": a.trials, "successes": a.successes,
                "peer_trials": b.trials, "peer_successes": b.successes,
                "speedup": SPEEDUP,
                "note": f"median of the trials that succeeded; ours {a.trials} trials, "
                        f"MAVProxy {b.trials}; SITL at {SPEEDUP:g}x",
            }
            if a.errors or b.errors:
                entry["errors"] = sorted(set(a.errors))
                entry["peer_errors"] = sorted(set(b.errors))
            if censored:
                entry["peer_censored"] = True
                entry["peer_projected_s"] = _round(b.projected_s, 1)
            if value is None:  # nothing succeeded: report the cap, marked
                entry["value"] = OURS_CAP_S
                entry["all_failed"] = True
            out[f"gcs_mission_{op}_{ITEMS}_loss{pct}_s"] = entry
        for who, case in (("ours", ours[(op, LOSS)]), ("mavproxy", theirs[(op, LOSS)])):
            out[f"gcs_mission_{op}_{ITEMS}_loss{round(LOSS * 100)}_successes_{who}"] = {
                "value": case.successes, "unit": f"of {case.trials} trials",
                "target": case.trials if who == "ours" else None, "peer": None}
    return out


def run() -> dict[str, dict]:
    from firmware_sim.testing import SitlProcess

    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp_text:
        tmp = Path(tmp_text)
        # Real time: record telemetry, then the link-loss cuts.
        with SitlProcess(tmp / "rt", speedup=1.0, zenoh=False) as sitl:
            time.sleep(2.0)  # past start-up
            recording = _record(dict(sitl.ports), RECORD_S)
            cuts = asyncio.run(_link_loss(sitl.ground_port("2g4")))
        fleet = _fleet(recording)
        # 10x: missions, ours then MAVProxy, on the same SITL and link.
        state = tmp / "fast"
        with SitlProcess(state, speedup=SPEEDUP) as sitl:
            from link_models.zenoh_session import FaultClient

            session = sitl.open_zenoh()
            try:
                fault = FaultClient(session, sitl.sysid)
                alts = _Altitudes()
                ours = asyncio.run(_ours_missions(sitl.ground_port("2g4"), state, fault, alts))
                work = tmp / "mavproxy"
                work.mkdir()
                theirs = _mavproxy_missions(sitl.ground_port("2g4"), state, work, fault, alts)
            finally:
                session.close()
    results.update(_mission_entries(ours, theirs))
    results["gcs_link_loss_detection_s"] = {
        "value": _round(statistics.median(cuts)) if cuts else 10.0, "unit": "s",
        "better": "lower", "target": LINK_LOSS_TARGET_S, "peer": None,
        "cuts": [round(c, 3) for c in cuts], "detected": len(cuts), "of": CUTS,
        "note": "from the last datagram forwarded to on_link_change(up=False); MAVProxy's "
                "documented 5 s is not measured here"}
    # On a loaded machine the replay can fall behind; the CPU is then scaled up to the offered
    # rate (never down), so the figure stands for every message the 50 vehicles send.
    scale = max(1.0, fleet["offered_messages_per_s"] / max(fleet["messages_per_s"], 1.0))
    results["gcs_telemetry_50_vehicles_cpu"] = {
        "value": round(fleet["cpu_pct"] * scale, 1), "unit": "% of a core",
        "target": CPU_TARGET_PCT, "peer": None, "measured_cpu_pct": round(fleet["cpu_pct"], 1),
        "messages_per_s": round(fleet["messages_per_s"]),
        "offered_messages_per_s": round(fleet["offered_messages_per_s"]),
        "cpu_us_per_message": round(1e4 * fleet["cpu_pct"] / max(fleet["messages_per_s"], 1.0),
                                    1),
        "vehicles_discovered": fleet["vehicles"]}
    results["gcs_telemetry_50_vehicles_discovered"] = {
        "value": fleet["vehicles"], "unit": "vehicles", "target": VEHICLES, "peer": None}
    return results


if __name__ == "__main__":
    t0 = time.monotonic()
    print(json.dumps(run(), indent=2))
    print(f"took {time.monotonic() - t0:.0f} s", file=sys.stderr)
