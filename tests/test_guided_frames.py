"""Frames, type masks and limits of the guided commands, as a ground station sees them: the
SITL's own core (``Sitl``) stepped in this process on simulated time, its wired endpoint an
in-memory port, and the ground side plain pymavlink frames. What is checked is what a client
reads back: COMMAND_ACK, STATUSTEXT, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ATTITUDE, VFR_HUD.

- DO_REPOSITION by COMMAND_INT: AMSL and relative altitudes reach their height, the terrain
  frame and out-of-range values are refused with the reason; by COMMAND_LONG it is
  COMMAND_INT_ONLY, as ArduCopter answers.
- SET_POSITION_TARGET_GLOBAL_INT and _LOCAL_NED: velocity only (lat = lon = 0 ignored), yaw
  only, positions in local frames, refusals (one STATUSTEXT a second for a bad 50 Hz stream)
  that leave the previous target flying.
- DO_CHANGE_SPEED: capped above the limit, refused below the minimum, and a later speed
  applies to the leg being flown; a mission's bad speed item is reported and skipped.
- MANUAL_CONTROL and RC_CHANNELS_OVERRIDE addressed to another system are ignored.
"""

from __future__ import annotations

import math

import pytest

from firmware_sim.sitl.vehicle import Sitl, SitlConfig
from firmware_sim.testing import MemoryPort
from protocols.base import Peer, mavlink
from protocols.command import statustext_of
from protocols.mission import MissionClient, MissionItem
from protocols.vocabulary import LINKS

M = mavlink
GUIDED, ALT_HOLD, AUTO = 4, 2, 3
M_PER_DEG = 111_195.0
IGNORE_POS = 0b111
IGNORE_VEL = 0b111 << 3
IGNORE_ACC = 0b111 << 6
IGNORE_YAW, IGNORE_YAW_RATE = 1024, 2048
VELOCITY_ONLY = IGNORE_POS | IGNORE_ACC | IGNORE_YAW | IGNORE_YAW_RATE
POSITION_ONLY = IGNORE_VEL | IGNORE_ACC | IGNORE_YAW | IGNORE_YAW_RATE
YAW_ONLY = IGNORE_POS | IGNORE_VEL | IGNORE_ACC | IGNORE_YAW_RATE


_Port = MemoryPort


class Ground:
    """A ground station (system 255, component 190) on the vehicle's wired link. The vehicle
    has a 3000 mAh pack (the paper's 400 mAh gives half a minute of flight, docs/vehicle.md),
    as the interop tests fit it."""

    def __init__(self) -> None:
        self.ports = {link: _Port(link) for link in LINKS}
        self.sitl = Sitl(SitlConfig(vehicle_params={"lipo_capacity_mah": "3000"}), self.ports)
        self.enc = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.dec = M.MAVLink(None)
        self.latest: dict[str, object] = {}
        self.texts: list[str] = []
        self.acks: list = []
        self.reached: list[int] = []
        self.mission_msgs: list = []
        self._beat = 0.0

    @property
    def now(self) -> float:
        return self.sitl.time_s

    def send(self, msg) -> None:
        self.ports["wired"].inbox.append(bytes(msg.pack(self.enc)))

    def run(self, seconds: float, until=None, every: float | None = None, each=None) -> bool:
        """Step ``seconds`` of simulated time, beating at 1 Hz; ``each`` is called every
        ``every`` s (a stream); stops early, True, once ``until()`` holds."""
        end, next_each = self.now + seconds, self.now
        while self.now < end:
            if self.now >= self._beat:
                self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID,
                                                      0, 0, 0, 3))
                self._beat = self.now + 1.0
            if each is not None and self.now >= next_each:
                each()
                next_each = self.now + every
            for _ in range(4):
                self.sitl.step()
            self._read()
            if until is not None and until():
                return True
        return until is None

    def _read(self) -> None:
        port = self.ports["wired"]
        for data in port.sent:
            for msg in self.dec.parse_buffer(data) or []:
                kind = msg.get_type()
                self.latest[kind] = msg
                if kind == "STATUSTEXT":
                    self.texts.append(statustext_of(msg))
                elif kind == "COMMAND_ACK":
                    self.acks.append(msg)
                elif kind == "MISSION_ITEM_REACHED":
                    self.reached.append(msg.seq)
                elif kind.startswith("MISSION_"):
                    self.mission_msgs.append(msg)
        port.sent.clear()

    # -- what a client reads -------------------------------------------------------------
    @property
    def rel_alt(self) -> float:
        return self.latest["GLOBAL_POSITION_INT"].relative_alt / 1000.0

    @property
    def local(self):
        return self.latest["LOCAL_POSITION_NED"]

    @property
    def home_amsl(self) -> float:
        return self.latest["HOME_POSITION"].altitude / 1000.0

    def command(self, command: int, *params: float, frame: int | None = None,
                x: int = 0, y: int = 0):
        """Send a command (COMMAND_INT when ``frame`` is given) and return its ACK."""
        self.acks.clear()
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        if frame is None:
            self.send(M.MAVLink_command_long_message(1, 1, command, 0, *p))
        else:
            self.send(M.MAVLink_command_int_message(1, 1, frame, command, 0, 0, *p[:4], x, y,
                                                    p[6]))
        assert self.run(2.0, until=lambda: any(a.command == command for a in self.acks))
        return next(a for a in self.acks if a.command == command)

    def fly(self, alt: float = 3.0) -> Ground:
        """Armed in GUIDED and hovering at ``alt`` above home."""
        self.run(3.0)  # the estimator settles
        assert self.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == 0
        assert self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt).result == 0
        assert self.run(20.0, until=lambda: self.rel_alt > alt - 0.2)
        self.run(1.0)
        return self

    def target_global(self, mask: int, lat: float = 0.0, lon: float = 0.0, alt: float = 0.0,
                      vel=(0.0, 0.0, 0.0), yaw: float = 0.0, frame: int | None = None,
                      lat_int: int | None = None) -> None:
        frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if frame is None else frame
        lat_e7 = round(lat * 1e7) if lat_int is None else lat_int
        self.send(M.MAVLink_set_position_target_global_int_message(
            self.sitl.time_boot_ms, 1, 1, frame, mask, lat_e7, round(lon * 1e7), alt,
            *vel, 0.0, 0.0, 0.0, yaw, 0.0))

    def target_local(self, mask: int, frame: int, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0),
                     yaw: float = 0.0) -> None:
        self.send(M.MAVLink_set_position_target_local_ned_message(
            self.sitl.time_boot_ms, 1, 1, frame, mask, *pos, *vel, 0.0, 0.0, 0.0, yaw, 0.0))

    def offset(self, north: float, east: float) -> tuple[float, float]:
        """(lat, lon) of a point north/east metres from home."""
        home = self.sitl.home
        lat, lon, _ = home.ned_to_geodetic(north, east, 0.0)
        return lat, lon


def near(value: float, expected: float, tol: float) -> bool:
    return abs(value - expected) <= tol


@pytest.fixture
def ground() -> Ground:
    return Ground()


# --- DO_REPOSITION ---------------------------------------------------------------------------

def test_reposition_in_amsl_and_relative_frames_reaches_the_height_asked(ground):
    g = ground.fly(3.0)
    lat, lon = g.offset(4.0, 0.0)
    ack = g.command(M.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, 0, 0, g.home_amsl + 5.0,
                    frame=M.MAV_FRAME_GLOBAL, x=round(lat * 1e7), y=round(lon * 1e7))
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert g.run(25.0, until=lambda: near(g.local.x, 4.0, 0.5) and near(g.rel_alt, 5.0, 0.3))
    g.run(3.0)
    assert near(g.rel_alt, 5.0, 1.0)  # AMSL home + 5 is 5 m above home, and stays there
    assert near(g.latest["GLOBAL_POSITION_INT"].alt / 1000.0, g.home_amsl + 5.0, 1.0)

    ack = g.command(M.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, 0, 0, 4.0,
                    frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=round(lat * 1e7),
                    y=round(lon * 1e7))
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert g.run(20.0, until=lambda: near(g.rel_alt, 4.0, 0.2))
    g.run(3.0)
    assert near(g.rel_alt, 4.0, 1.0)


def test_reposition_refusals_say_why_and_keep_the_vehicle_where_it_was(ground):
    g = ground.fly(3.0)
    x0, y0 = g.local.x, g.local.y  # the estimate's hover point (GPS error: not 0, 0)
    lat, lon = g.offset(4.0, 0.0)
    x, y = round(lat * 1e7), round(lon * 1e7)
    cases = [
        (M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, x, y, 5.0, M.MAV_RESULT_FAILED,
         "reposition: terrain frame: no terrain data"),
        (M.MAV_FRAME_LOCAL_NED, x, y, 5.0, M.MAV_RESULT_DENIED,
         "reposition: frame 1 is not a global frame"),
        (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x, y, 1e30, M.MAV_RESULT_DENIED,
         "Reposition refused: alt 1e+30 m > 100 m max"),
        (M.MAV_FRAME_GLOBAL_INT, 2**31 - 2, y, 60.0, M.MAV_RESULT_DENIED,
         "reposition: lat 214.7483646 out of range"),
        (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0, 0, 5.0, M.MAV_RESULT_DENIED,
         "reposition: lat and lon both 0"),
    ]
    for frame, cx, cy, z, result, text in cases:
        g.texts.clear()
        ack = g.command(M.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, 0, 0, z, frame=frame,
                        x=cx, y=cy)
        assert (ack.result, g.texts[-1:]) == (result, [text])
    ack = g.command(M.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, lat, lon, 5.0)
    assert ack.result == M.MAV_RESULT_COMMAND_INT_ONLY  # as ArduCopter: it needs a frame
    assert g.texts[-1] == "reposition: send it as COMMAND_INT (a frame)"
    g.run(3.0)
    assert near(g.local.x, x0, 0.5) and near(g.local.y, y0, 0.5) and near(g.rel_alt, 3.0, 0.5)


# --- SET_POSITION_TARGET -----------------------------------------------------------------------

def test_velocity_only_global_target_flies_the_velocity_not_to_0_0(ground):
    g = ground.fly(3.0)
    start = (g.local.x, g.local.y)
    # lat = lon = 0 with the position bits ignored: the velocity, 1 m/s north, is all it asks.
    stream = lambda: g.target_global(VELOCITY_ONLY, vel=(1.0, 0.0, 0.0))  # noqa: E731
    g.run(6.0, every=0.1, each=stream)
    hud = g.latest["GLOBAL_POSITION_INT"]
    assert near(hud.vx / 100.0, 1.0, 0.15) and near(hud.vy / 100.0, 0.0, 0.15)
    assert g.local.x - start[0] > 4.0 and near(g.local.y, start[1], 0.5)
    assert near(g.rel_alt, 3.0, 0.3)
    # The stream stops: GUIDED stops the vehicle after its 3 s timeout, and holds there.
    g.run(5.0)
    stopped = g.local.x
    g.run(2.0)
    assert near(g.local.x, stopped, 0.3) and near(g.rel_alt, 3.0, 0.3)


def test_yaw_only_target_turns_in_place(ground):
    g = ground.fly(3.0)
    x0, y0 = g.local.x, g.local.y
    g.target_global(YAW_ONLY, yaw=math.radians(90.0))
    assert g.run(10.0, until=lambda: near(g.latest["ATTITUDE"].yaw, math.pi / 2, 0.05))
    g.run(2.0)
    assert near(g.latest["ATTITUDE"].yaw, math.pi / 2, 0.05)
    assert near(g.local.x, x0, 0.5) and near(g.local.y, y0, 0.5) and near(g.rel_alt, 3.0, 0.3)


def test_bad_global_targets_are_refused_once_a_second_and_the_last_target_stays(ground):
    g = ground.fly(3.0)
    lat, lon = g.offset(5.0, 0.0)
    g.target_global(POSITION_ONLY, lat, lon, 4.0)
    g.run(1.0)
    g.texts.clear()
    bad = {"POS_TARGET_GLOBAL: lat 214.7483647 out of range":
           lambda: g.target_global(POSITION_ONLY, lat_int=2**31 - 1, lon=lon, alt=4.0),
           "POS_TARGET_GLOBAL: alt 1e+30 m > 100 m max":
           lambda: g.target_global(POSITION_ONLY, lat, lon, 1e30),
           "POS_TARGET_GLOBAL: speed 9 m/s > 3.00 max":
           lambda: g.target_global(VELOCITY_ONLY, vel=(9.0, 0.0, 0.0))}
    for text, stream in bad.items():  # 50 Hz for 2.5 s: 125 refusals, said 2 or 3 times
        g.texts.clear()
        g.run(2.5, every=0.02, each=stream)
        assert set(g.texts) == {text} and 2 <= len(g.texts) <= 3, g.texts
    # Nothing was half-applied: the target before the bad ones is where it flies.
    assert g.run(20.0, until=lambda: near(g.local.x, 5.0, 0.3) and near(g.rel_alt, 4.0, 0.3))
    g.run(1.5)
    g.texts.clear()
    g.target_global(POSITION_ONLY & ~IGNORE_POS | 0b100, lat, lon, 4.0)  # z alone ignored
    g.run(1.2)
    g.target_global(POSITION_ONLY, lat, lon, 4.0, frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
    g.run(0.2)
    assert g.texts == ["POS_TARGET_GLOBAL: mask: x,y,z must match",
                       "POS_TARGET_GLOBAL: terrain frame: no terrain data"]


def test_local_ned_position_then_velocity(ground):
    g = ground.fly(3.0)
    g.target_local(POSITION_ONLY, M.MAV_FRAME_LOCAL_NED, pos=(4.0, 2.0, -4.0))
    assert g.run(25.0, until=lambda: near(g.local.x, 4.0, 0.3) and near(g.local.y, 2.0, 0.3)
                 and near(g.local.z, -4.0, 0.3))
    # Body frame, heading north: 1 m/s forward is 1 m/s north; climbing 0.5 m/s.
    stream = lambda: g.target_local(VELOCITY_ONLY, M.MAV_FRAME_BODY_NED,  # noqa: E731
                                    vel=(1.0, 0.0, -0.5))
    g.run(4.0, every=0.1, each=stream)
    assert near(g.local.vx, 1.0, 0.15) and near(g.local.vy, 0.0, 0.15)
    assert near(g.local.vz, -0.5, 0.15)
    g.texts.clear()
    g.target_local(POSITION_ONLY, M.MAV_FRAME_LOCAL_FRD, pos=(1.0, 0.0, 0.0))
    g.run(0.2)
    assert g.texts == ["POS_TARGET_LOCAL: frame 20 unsupported"]


# --- DO_CHANGE_SPEED ------------------------------------------------------------------------------

def test_change_speed_caps_refuses_and_a_later_speed_applies_to_the_leg(ground):
    g = ground.fly(3.0)
    cases = [((1, 10.0), M.MAV_RESULT_ACCEPTED, "Speed 10 m/s capped to 3.00 m/s"),
             ((1, 1e-45), M.MAV_RESULT_DENIED, "Speed 1.4e-45 m/s refused: min 0.20 m/s"),
             ((2, 0.01), M.MAV_RESULT_DENIED, "Climb 0.01 m/s refused: min 0.10 m/s"),
             ((1, -1.0), M.MAV_RESULT_DENIED, "Speed -1 m/s refused: must be > 0"),
             ((7, 1.0), M.MAV_RESULT_DENIED, "Change speed refused: type 7 (0-3 known)")]
    for (kind, speed), result, text in cases:
        g.texts.clear()
        ack = g.command(M.MAV_CMD_DO_CHANGE_SPEED, kind, speed, -1)
        assert (ack.result, g.texts[-1:]) == (result, [text])
    # A leg begun at the slowest speed picks up a normal one given on the way.
    assert g.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 0.2, -1).result == M.MAV_RESULT_ACCEPTED
    lat, lon = g.offset(30.0, 0.0)
    g.target_global(POSITION_ONLY, lat, lon, 3.0)
    g.run(5.0)
    assert g.latest["VFR_HUD"].groundspeed < 0.3
    assert g.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0, -1).result == M.MAV_RESULT_ACCEPTED
    g.run(6.0)
    assert g.latest["VFR_HUD"].groundspeed > 2.5


def _upload(g: Ground, items: list[MissionItem]) -> None:
    client = MissionClient(Peer(1, 1), Peer(255, 190))
    for msg in client.start_upload(items, g.now):
        g.send(msg)

    def pump() -> None:
        msgs, g.mission_msgs[:] = list(g.mission_msgs), []
        out = client.tick(g.now)
        for msg in msgs:
            out += client.receive(msg, g.now)
        for msg in out:
            g.send(msg)

    g.run(10.0, until=lambda: client.result is not None, every=0.01, each=pump)
    assert client.result is not None and client.result.ok, client.result


def test_a_mission_reports_a_bad_speed_and_flies_on(ground):
    g = ground
    lat, lon = g.offset(6.0, 0.0)
    home = MissionItem(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT)
    items = [home,
             MissionItem(1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_TAKEOFF, z=3.0),
             MissionItem(2, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, param1=1,
                         param2=1e-45, param3=-1),
             MissionItem(3, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                         x=round(lat * 1e7), y=round(lon * 1e7), z=3.0),
             MissionItem(4, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, param1=1,
                         param2=1.0, param3=-1),
             MissionItem(5, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                         x=round(lat * 1e7), y=round(g.offset(6.0, 4.0)[1] * 1e7), z=3.0)]
    g.run(3.0)
    _upload(g, items)
    assert g.command(M.MAV_CMD_DO_SET_MODE, 1, AUTO).result == 0
    assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert g.run(60.0, until=lambda: 5 in g.reached)
    assert "Item 2 Speed 1.4e-45 m/s refused: min 0.20 m/s" in g.texts
    assert g.reached[:3] == [1, 3, 5]


# --- targeted messages --------------------------------------------------------------------------

def test_pilot_input_for_another_system_is_ignored(ground):
    g = ground.fly(3.0)
    assert g.command(M.MAV_CMD_DO_SET_MODE, 1, ALT_HOLD).result == 0
    climb = lambda target: g.send(  # noqa: E731 - full throttle: climb
        M.MAVLink_manual_control_message(target, 0, 0, 1000, 0, 0))
    override = lambda target: g.send(  # noqa: E731 - ch3 high: climb
        M.MAVLink_rc_channels_override_message(target, 1, 1500, 1500, 2000, 1500,
                                               0, 0, 0, 0))
    for send in (climb, override):
        g.run(3.0, every=0.1, each=lambda send=send: send(2))  # to system 2: not us
        assert near(g.rel_alt, 3.0, 0.3)
    g.run(2.0, every=0.1, each=lambda: climb(1))
    assert g.rel_alt > 4.0


def test_takeoff_by_command_int_in_amsl(ground):
    g = ground
    g.run(3.0)
    assert g.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == 0
    assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    g.texts.clear()
    ack = g.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 4.0,
                    frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT)
    assert (ack.result, g.texts[-1:]) == (M.MAV_RESULT_FAILED,
                                          ["takeoff: terrain frame: no terrain data"])
    ack = g.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, g.home_amsl + 4.0,
                    frame=M.MAV_FRAME_GLOBAL)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert g.run(20.0, until=lambda: g.rel_alt > 3.8)
    g.run(3.0)
    assert near(g.rel_alt, 4.0, 0.5)


# --- the pure readers (autopilot.targets) -------------------------------------------------------

def _local(frame: int, mask: int, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0),
           yaw: float = 0.0, yaw_rate: float = 0.0):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *pos, *vel,
                                                           *acc, yaw, yaw_rate)


def test_body_frames_turn_by_the_heading_and_offset_from_here():
    from firmware_sim.autopilot.targets import local_ned_target

    here, east = (10.0, 5.0, -3.0), math.pi / 2
    t = local_ned_target(_local(M.MAV_FRAME_BODY_NED, IGNORE_ACC | IGNORE_YAW_RATE,
                                pos=(2.0, 0.0, -1.0), vel=(1.0, 0.0, 0.0), yaw=0.5), here, east)
    assert t.position == pytest.approx((10.0, 7.0, 4.0))  # 2 m forward = 2 m east; 1 m up
    assert t.velocity == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)
    assert t.yaw == pytest.approx(0.5 + east) and t.yaw_rate is None
    t = local_ned_target(_local(M.MAV_FRAME_LOCAL_OFFSET_NED, POSITION_ONLY, pos=(1.0, 0.0, 0.0)),
                         here, east)
    assert t.position == pytest.approx((11.0, 5.0, 3.0)) and t.velocity is None


@pytest.mark.parametrize(("mask", "acc", "reason"), [
    (POSITION_ONLY & ~IGNORE_ACC, (0.0, 0.0, 0.0), None),  # zero acceleration: flown as is
    (POSITION_ONLY & ~IGNORE_ACC, (0.0, 0.5, 0.0), "acceleration unsupported"),
    ((POSITION_ONLY & ~IGNORE_ACC) | 512, (0.0, 0.0, 0.0), "force setpoints unsupported"),
    (POSITION_ONLY | 0b111, (0.0, 0.0, 0.0), "mask ignores everything"),
    (POSITION_ONLY & ~(1 << 4), (0.0, 0.0, 0.0), "mask: vx,vy,vz must match"),
])
def test_masks_that_are_refused(mask, acc, reason):
    from firmware_sim.autopilot.targets import TargetError, local_ned_target

    msg = _local(M.MAV_FRAME_LOCAL_NED, mask, pos=(1.0, 2.0, -3.0), acc=acc)
    if reason is None:
        assert local_ned_target(msg, (0.0, 0.0, 0.0), 0.0).position == (1.0, 2.0, 3.0)
        return
    with pytest.raises(TargetError) as err:
        local_ned_target(msg, (0.0, 0.0, 0.0), 0.0)
    assert str(err.value) == reason


def test_command_lat_lon_reads_int32_max_as_here():
    from firmware_sim.autopilot.targets import TargetError, command_lat_lon

    lat, lon = command_lat_lon(2**31 - 1, 2**31 - 1)
    assert math.isnan(lat) and math.isnan(lon)
    assert command_lat_lon(517463000, -12585000) == pytest.approx((51.7463, -1.2585))
    for x, y, reason in ((2**31 - 1, 1, "lat and lon: give both or neither"),
                         (0, 0, "lat and lon both 0"),
                         (1, 1_900_000_000, "lon 190.0000000 out of range")):
        with pytest.raises(TargetError, match=reason):
            command_lat_lon(x, y)
