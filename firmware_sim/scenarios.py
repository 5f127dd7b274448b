"""Short open-loop physics scenarios with a telemetry summary (the demo until the autopilot).

- drop: released above the river, the vehicle splashes down and settles afloat;
- dive: from afloat, the heave motor drives it under; released, it rises and floats again;
- swim: afloat, the rear motors push it forward, then turn it by running opposite.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.dynamics import D_HULL_DEPTH, D_IMMERSION
from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.integrator import DEFAULT_RATE_HZ
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
from firmware_sim.vehicle.rotation import quat_to_euler, quat_to_rotmat
from firmware_sim.vehicle.sim import VehicleSim
from firmware_sim.vehicle.state import POS, QUAT, VEL, make_input, make_state
from protocols.vocabulary import Medium
from world.world import World

if TYPE_CHECKING:
    from protocols.mission import MissionItem
    from world.geo import Home

InputFn = Callable[[float], np.ndarray]


@dataclass(frozen=True)
class Telemetry:
    """The run sampled at every step: time (s), states (n, 20), immersion, hull depth (m),
    medium, and the charge each battery gave (mAh)."""

    time_s: np.ndarray
    states: np.ndarray
    immersion: np.ndarray
    hull_depth_m: np.ndarray
    medium: list[Medium]
    aerial_mah: np.ndarray
    aquatic_mah: np.ndarray


def run(x0: np.ndarray, inputs: InputFn, duration_s: float, p: VehicleParams, world: World,
        rate_hz: float = DEFAULT_RATE_HZ) -> Telemetry:
    """Integrate open loop with ``inputs(t)`` held over each step."""
    sim = VehicleSim(p, world, x0, rate_hz)
    n = round(duration_s * rate_hz)
    states = np.empty((n + 1, x0.size))
    immersion = np.empty(n + 1)
    hull = np.empty(n + 1)
    aerial = np.empty(n + 1)
    aquatic = np.empty(n + 1)
    media: list[Medium] = []
    for k in range(n + 1):
        states[k] = sim.state
        immersion[k] = sim.diag[D_IMMERSION]
        hull[k] = sim.diag[D_HULL_DEPTH]
        aerial[k] = sim.aerial.charge_used_mah
        aquatic[k] = sim.aquatic.charge_used_mah
        media.append(sim.medium)
        if k < n:
            sim.step(inputs(sim.time_s))
    return Telemetry(np.arange(n + 1) / rate_hz, states, immersion, hull, media, aerial, aquatic)


def transitions(t: Telemetry) -> list[tuple[float, Medium]]:
    """(time, medium) at the start and at every change of medium."""
    out = [(float(t.time_s[0]), t.medium[0])]
    for k in range(1, len(t.medium)):
        if t.medium[k] != t.medium[k - 1]:
            out.append((float(t.time_s[k]), t.medium[k]))
    return out


def settle_time_s(t: Telemetry, speed_m_s: float = 0.01) -> float | None:
    """First time after which the vertical speed stays under ``speed_m_s``."""
    vz = np.abs(_world_velocity(t)[:, 2])
    moving = np.nonzero(vz >= speed_m_s)[0]
    if moving.size == 0:
        return 0.0
    last = moving[-1]
    return None if last + 1 >= vz.size else float(t.time_s[last + 1])


def _world_velocity(t: Telemetry) -> np.ndarray:
    return np.array([quat_to_rotmat(s[QUAT:QUAT + 4]) @ s[VEL:VEL + 3] for s in t.states])


@dataclass(frozen=True)
class Summary:
    """What a person looks at after a scenario."""

    name: str
    lines: list[str]
    telemetry: Telemetry | None  # the open-loop runs keep every step; the cycle does not


RIVER_POINT = (30.0, 0.0)  # NED north, east: in the river, 20 m west of the bridge's pier


def drop_onto_water(p: VehicleParams = DEFAULT_PARAMS, world: World | None = None,
                    height_m: float = 1.0, duration_s: float = 15.0) -> Summary:
    """Release the vehicle ``height_m`` above the river, rotors off; it splashes and floats."""
    world = world or World()
    x0 = make_state(position_ned=(*RIVER_POINT, -height_m))
    idle = make_input()
    tel = run(x0, lambda _t: idle, duration_s, p, world)
    eq = floating_equilibrium(p, world.fluid.density_kg_m3)
    z = tel.states[:, POS + 2]
    vz = _world_velocity(tel)[:, 2]
    impact = next((tel.time_s[k] for k in range(z.size) if tel.immersion[k] > 0.0), None)
    settle = settle_time_s(tel)
    freeboard = p.hull_semi_z_m - tel.hull_depth_m[-1]
    lines = [
        f"released {height_m:.2f} m above the {world.fluid.name} river at N {RIVER_POINT[0]:.0f} "
        f"m, E {RIVER_POINT[1]:.0f} m, rotors off",
        f"splashdown at t = {impact:.2f} s at {np.max(vz):.2f} m/s" if impact is not None
        else "never reached the water",
        f"deepest centre of mass {np.max(z) * 100:.1f} cm below the surface",
        f"settled (|vz| < 1 cm/s) after {settle:.1f} s" if settle is not None
        else "still bobbing at the end",
        f"floats with {freeboard * 1000:.1f} mm freeboard (closed form "
        f"{eq.freeboard_m * 1000:.1f} mm), immersed fraction {tel.immersion[-1]:.3f}",
        "medium: " + ", ".join(f"{m.name} at {s:.2f} s" for s, m in transitions(tel)),
    ]
    return Summary("drop onto the water", lines, tel)


def dive_and_surface(p: VehicleParams = DEFAULT_PARAMS, world: World | None = None,
                     push_s: float = 4.0, duration_s: float = 14.0) -> Summary:
    """From afloat, drive the heave motor down for ``push_s``, then let go."""
    world = world or World()
    eq = floating_equilibrium(p, world.fluid.density_kg_m3)
    x0 = make_state(position_ned=(*RIVER_POINT, eq.centre_of_mass_depth_m))
    down, idle = make_input(heave=1.0), make_input()
    tel = run(x0, lambda t: down if t < push_s else idle, duration_s, p, world)
    z = tel.states[:, POS + 2]
    deepest = int(np.argmax(z))
    lines = [
        f"afloat in the {world.fluid.name} river; heave motor full down for {push_s:.0f} s, "
        "then off",
        f"deepest {z[deepest]:.2f} m at t = {tel.time_s[deepest]:.1f} s",
        f"back afloat at the end: centre of mass {z[-1] * 100:.1f} cm deep "
        f"(floating {eq.centre_of_mass_depth_m * 100:.1f} cm)",
        "medium: " + ", ".join(f"{m.name} at {s:.2f} s" for s, m in transitions(tel)),
        f"aquatic NiMH gave {tel.aquatic_mah[-1]:.2f} mAh of its {p.nimh_capacity_mah:g} mAh",
    ]
    return Summary("dive and surface", lines, tel)


def swim(p: VehicleParams = DEFAULT_PARAMS, world: World | None = None,
         forward_s: float = 8.0, turn_s: float = 4.0) -> Summary:
    """Afloat, both rear motors forward for ``forward_s``, then opposite for ``turn_s``."""
    world = world or World()
    eq = floating_equilibrium(p, world.fluid.density_kg_m3)
    x0 = make_state(position_ned=(*RIVER_POINT, eq.centre_of_mass_depth_m))
    ahead, turn = make_input(rear_left=1.0, rear_right=1.0), make_input(rear_left=1.0,
                                                                        rear_right=-1.0)
    tel = run(x0, lambda t: ahead if t < forward_s else turn, forward_s + turn_s, p, world)
    k = round(forward_s * DEFAULT_RATE_HZ)
    speed = float(np.linalg.norm(_world_velocity(tel)[k, :2]))
    yaw = np.unwrap([quat_to_euler(s[QUAT:QUAT + 4])[2] for s in tel.states[k:]])
    turned = np.degrees(yaw[-1] - yaw[0])
    travelled = np.linalg.norm(tel.states[k, POS:POS + 2] - tel.states[0, POS:POS + 2])
    lines = [
        f"afloat; rear motors full ahead for {forward_s:.0f} s, then opposite for {turn_s:.0f} s",
        f"surface speed {speed:.2f} m/s after {travelled:.1f} m",
        f"turned {turned:+.0f}° (right positive) in {turn_s:.0f} s",
        f"aquatic NiMH gave {tel.aquatic_mah[-1]:.2f} mAh of its {p.nimh_capacity_mah:g} mAh",
    ]
    return Summary("swim on the surface", lines, tel)


def _item(home: Home, seq: int, cmd: int, north: float | None = None,
          east: float | None = None, z: float = 0.0, p1: float = 0.0) -> MissionItem:
    """A mission item at (north, east) m from home; None: "here" (lat = lon = 0)."""
    from protocols.base import mavlink
    from protocols.mission import MissionItem

    x = y = 0
    if north is not None:
        if east is None:
            raise ValueError("a mission item at a north needs an east too")
        lat, lon, _ = home.ned_to_geodetic(north, east, 0.0)
        x, y = round(lat * 1e7), round(lon * 1e7)
    return MissionItem(seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, param1=p1, x=x, y=y,
                       z=z)


def amphibious_cycle(p: VehicleParams = DEFAULT_PARAMS, world: World | None = None) -> Summary:
    """The autopilot flies the whole cycle from home, closed loop on its own estimate: AUTO
    takeoff and splashdown on the river, AQUA_AUTO dive to 1.5 m, a 5 s inspection at depth,
    surfacing, a GUIDED takeoff from the water, and a landing back on the river."""
    from firmware_sim.autopilot.closed_loop import ClosedLoop
    from firmware_sim.autopilot.events import ItemReached, MissionFinished
    from firmware_sim.autopilot.modes import Mode
    from protocols.base import mavlink as m

    world = world or World()
    loop = ClosedLoop.start(world=world, vehicle=p)
    ap, home, lines = loop.ap, loop.ap.home, []

    def finished(count: int) -> Callable[[], bool]:
        return lambda: len(loop.of_type(MissionFinished)) >= count

    def stage(text: str, t0: float) -> None:
        n, e, d = loop.truth_position
        lines.append(f"{loop.now:6.1f} s  {text} ({loop.now - t0:.1f} s): mode {ap.mode.name}, "
                     f"{ap.medium.name.lower()}, at N {n:.1f} E {e:.1f} m, "
                     f"{'depth' if d > 0 else 'height'} {abs(d):.2f} m")

    try:
        ap.set_mission([_item(home, 0, m.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0),
                        _item(home, 1, m.MAV_CMD_NAV_TAKEOFF, z=3.0),
                        _item(home, 2, m.MAV_CMD_NAV_WAYPOINT, 12.0, 2.0, 3.0),
                        _item(home, 3, m.MAV_CMD_NAV_LAND, 12.0, 2.0)])
        loop.run(2.5)
        ap.set_mode(Mode.AUTO, loop.now)
        ap.arm(loop.now)
        t0 = loop.now
        loop.run_until(finished(1), 30.0)
        loop.run(1.0)
        stage("AUTO: took off, flew to the river, splashed down", t0)
        est = loop.estimate
        if est is None:  # the loop has run: there is one
            raise RuntimeError("no estimate after the first flight")
        n0, e0, _ = est.position_ned_m
        ap.set_mission([_item(home, 0, m.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0),
                        _item(home, 1, m.MAV_CMD_NAV_WAYPOINT, z=-1.5),
                        _item(home, 2, m.MAV_CMD_NAV_WAYPOINT, n0 + 4.0, e0, -1.5),
                        _item(home, 3, m.MAV_CMD_NAV_LOITER_TIME, n0 + 4.0, e0, -1.5, p1=5.0),
                        _item(home, 4, m.MAV_CMD_NAV_WAYPOINT, n0, e0, -1.5)])
        ap.set_mode(Mode.AQUA_AUTO, loop.now)
        loop.heartbeat_links = {"40m"}  # 2.4 GHz is dead under water
        t1, deepest = loop.now, [0.0]
        loop.run_until(finished(2), 120.0,
                       lambda lp: deepest.__setitem__(0, max(deepest[0], lp.sim.state[2])))
        stage(f"AQUA_AUTO: dove to {deepest[0]:.2f} m, swam 4 m, inspected 5 s, came back", t1)
        t2 = loop.now
        loop.run_until(lambda: ap.medium == Medium.SURFACE, 40.0)
        loop.run(2.0)
        stage("surfaced and floating", t2)
        loop.heartbeat_links = {"2g4", "40m"}
        ap.set_mode(Mode.GUIDED, loop.now)
        ap.takeoff(2.0, loop.now)
        t3 = loop.now
        loop.run_until(lambda: ap.air.takeoff_done, 15.0)
        stage("GUIDED: took off from the water", t3)
        ap.land(loop.now)
        t4 = loop.now
        loop.run_until(lambda: ap.air.landed, 20.0)
        loop.run(1.0)
        stage("LAND: back on the river", t4)
    except TimeoutError as exc:
        lines.append(f"stopped: {exc}")
    reached = len(loop.of_type(ItemReached))
    lines.append(f"mission items reached: {reached}; LiPo used "
                 f"{loop.sim.aerial_reading.consumed_mah:.0f} of {p.lipo_capacity_mah:g} mAh, "
                 f"NiMH {loop.sim.aquatic_reading.consumed_mah:.1f} of "
                 f"{p.nimh_capacity_mah:g} mAh")
    lines += [f"  says: {t}" for t in loop.texts()[-12:]]
    return Summary("the amphibious cycle, flown by the autopilot", lines, None)
