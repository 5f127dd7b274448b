"""The mission command set: what the executor does with each DO_/CONDITION_ item, and what
the vehicle refuses at upload and says why (unit level, with a stand-in vehicle)."""

from __future__ import annotations

import math

import pytest

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot.mission import UPLOAD_COMMANDS, MissionExecutor
from protocols.base import Peer, mavlink
from protocols.mission import MissionItem, MissionServer, UploadFailed, item_problem
from protocols.vocabulary import Medium

M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
WP = M.MAV_CMD_NAV_WAYPOINT


class _Nav:
    """A navigator that arrives when the test says; it keeps the yaw it is given."""

    def __init__(self) -> None:
        self.landed = False
        self.phase = "hold"
        self.hold_point = (0.0, 0.0, 10.0)
        self.yaw = 0.0
        self.heading = 0.0
        self.goals: list[tuple[float, float, float]] = []
        self.at_goal = True

    def goto(self, est, n, e, alt, **_kw):
        self.goals.append((n, e, alt))

    def hold(self, est, point=None):
        pass

    def face(self, heading):
        self.heading = heading

    def arrived(self, *args) -> bool:
        return self.at_goal


class _Est:
    def __init__(self) -> None:
        self.position_ned_m = (0.0, 0.0, -10.0)
        self.altitude_m = 10.0
        self.depth_m = -10.0
        self.euler_rad = (0.0, 0.0, 0.0)


class _Host:
    def __init__(self) -> None:
        self.now = 0.0
        self.medium = Medium.AIR
        self.family = "air"
        self.est = _Est()
        self.air, self.water = _Nav(), _Nav()
        self.finite_jumps_only = False
        self.events: list = []
        self.home = (0.0, 0.0)
        self.fence: list[int] = []

    def item_ned(self, lat, lon):
        return lat * 1e5, lon * 1e5  # 1e-5 degree = 1 m in this stand-in's world

    def home_alt_amsl(self):
        return 100.0

    @property
    def home_ned(self):
        return self.home

    @property
    def rtl_point(self):
        return self.home

    def setting(self, name):
        return {"wp_radius": 1.0, "aqua_radius": 1.0, "aqua_depth_tol": 0.2,
                "depth_max": 3.0, "rtl_alt": 15.0}[name]

    def mission_takeoff(self, alt):
        return None

    def change_speed_kind(self, kind, speed):
        pass

    def set_home_ne(self, n, e):
        self.home = (n, e)

    def fence_enable(self, setting):
        self.fence.append(setting)

    def emit(self, event):
        self.events.append(event)

    def mission_stopped(self, text):
        pass

    def mission_finished(self):
        pass

    def run(self, ex: MissionExecutor, seconds: float) -> None:
        for _ in range(round(seconds / 0.02)):
            ex.update(self)
            self.now += 0.02
            # the vehicle's yaw follows its setpoint at once
            self.est.euler_rad = (0.0, 0.0, self.air.yaw)

    def texts(self) -> list[str]:
        return [e.text for e in self.events if isinstance(e, ev.StatusText)]

    def reached(self) -> list[int]:
        return [e.seq for e in self.events if isinstance(e, ev.ItemReached)]


def _it(seq, cmd, p1=0.0, p2=0.0, p3=0.0, p4=0.0, n=0.0, e=0.0, z=10.0, frame=REL):
    return MissionItem(seq, frame, cmd, param1=p1, param2=p2, param3=p3, param4=p4,
                       x=round(n * 100), y=round(e * 100), z=z)


def _mission(*items: MissionItem) -> list[MissionItem]:
    return [_it(0, WP, z=0.0), *items]


def test_a_condition_holds_back_the_do_items_after_it_while_the_next_leg_flies():
    ex, host = MissionExecutor(), _Host()
    ex.load(_mission(
        _it(1, WP, n=10.0),
        _it(2, M.MAV_CMD_DO_SET_SERVO, p1=9, p2=1100),  # runs as item 1 completes
        _it(3, M.MAV_CMD_CONDITION_DELAY, p1=2.0),
        _it(4, M.MAV_CMD_DO_SET_SERVO, p1=9, p2=1900),  # 2 s into the leg to item 5
        _it(5, WP, n=20.0, p1=10.0)))  # holds 10 s there
    ex.start()
    host.run(ex, 0.1)
    servos = [e for e in host.events if isinstance(e, ev.PayloadAction)]
    assert [s.detail for s in servos] == ["servo 9 = 1100 us"]
    host.run(ex, 1.5)
    assert len([e for e in host.events if isinstance(e, ev.PayloadAction)]) == 1
    host.run(ex, 1.0)
    servos = [e for e in host.events if isinstance(e, ev.PayloadAction)]
    assert [s.detail for s in servos] == ["servo 9 = 1100 us", "servo 9 = 1900 us"]
    assert "Item 4 servo 9 = 1900 us" in host.texts()


def test_what_still_waits_when_the_leg_ends_is_dropped_as_ardupilot_drops_it():
    ex, host = MissionExecutor(), _Host()
    ex.load(_mission(
        _it(1, WP, n=10.0),
        _it(2, M.MAV_CMD_CONDITION_DELAY, p1=30.0),
        _it(3, M.MAV_CMD_DO_SET_RELAY, p1=0, p2=1),
        _it(4, WP, n=20.0), _it(5, WP, n=30.0)))
    ex.start()
    host.run(ex, 5.0)
    assert host.reached() == [1, 4, 5]
    assert not [e for e in host.events if isinstance(e, ev.PayloadAction)]


def test_condition_distance_waits_until_that_close_to_the_next_waypoint():
    ex, host = MissionExecutor(), _Host()
    ex.load(_mission(_it(1, WP, n=0.0, e=1.0),
                     _it(2, M.MAV_CMD_CONDITION_DISTANCE, p1=5.0),
                     _it(3, M.MAV_CMD_DO_DIGICAM_CONTROL, n=0.01),  # param5 (x) 1: shoot
                     _it(4, WP, n=50.0)))
    ex.start()
    host.run(ex, 0.02)  # item 1 reached; flying to item 4, 50 m away
    host.air.at_goal = False
    host.run(ex, 1.0)
    assert not [e for e in host.events if isinstance(e, ev.CameraTriggered)]
    host.est.position_ned_m = (46.0, 0.0, -10.0)
    host.run(ex, 0.1)
    shots = [e for e in host.events if isinstance(e, ev.CameraTriggered)]
    assert [(s.seq, s.image) for s in shots] == [(3, 1)]


def test_condition_yaw_turns_at_its_rate_and_is_met_at_the_heading():
    ex, host = MissionExecutor(), _Host()
    ex.load(_mission(_it(1, WP), _it(2, M.MAV_CMD_CONDITION_YAW, p1=90, p2=30, p3=1),
                     _it(3, M.MAV_CMD_DO_SET_SERVO, p1=5, p2=1500),
                     _it(4, WP, n=50.0)))
    host.air.at_goal = True
    ex.start()
    host.run(ex, 0.02)
    host.air.at_goal = False
    host.run(ex, 1.5)  # 30 deg/s: 45 degrees after 1.5 s
    assert math.degrees(host.air.yaw) == pytest.approx(45.0, abs=2.0)
    assert not [e for e in host.events if isinstance(e, ev.PayloadAction)]
    host.run(ex, 2.0)
    assert math.degrees(host.air.yaw) == pytest.approx(90.0, abs=0.1)
    assert [e.seq for e in host.events if isinstance(e, ev.PayloadAction)] == [3]


def test_an_roi_turns_the_vehicle_to_face_it_until_roi_none():
    ex, host = MissionExecutor(), _Host()
    ex.load(_mission(_it(1, WP), _it(2, M.MAV_CMD_DO_SET_ROI_LOCATION, n=0.0, e=30.0),
                     _it(3, WP, n=20.0, p1=1.0), _it(4, M.MAV_CMD_DO_SET_ROI_NONE),
                     _it(5, WP, n=30.0, p1=1.0)))
    ex.start()
    host.run(ex, 0.1)
    assert math.degrees(host.air.yaw) == pytest.approx(90.0)  # due east of the vehicle
    host.run(ex, 1.1)  # item 3's hold done: ROI off, yaw stays where it was
    assert ex.roi_ne is None


def test_loiter_turns_flies_a_circle_of_chords_then_completes():
    ex, host = MissionExecutor(), _Host()
    ex.load(_mission(_it(1, M.MAV_CMD_NAV_LOITER_TURNS, p1=2, p3=-10.0, n=20.0)))
    ex.start()
    host.run(ex, 5.0)
    assert host.reached() == [1]
    points = host.air.goals
    radii = {round(math.hypot(n - 20.0, e), 6) for n, e, _ in points}
    assert radii == {10.0}
    per_turn = (len(points) - 1) / 2
    assert per_turn >= 8 and per_turn == int(per_turn)


def test_loiter_unlim_never_completes():
    ex, host = MissionExecutor(), _Host()
    ex.load(_mission(_it(1, M.MAV_CMD_NAV_LOITER_UNLIM, n=5.0), _it(2, WP)))
    ex.start()
    host.run(ex, 30.0)
    assert host.reached() == [] and ex.running and ex.current == 1


def test_set_home_fence_land_start_and_an_unknown_command():
    ex, host = MissionExecutor(), _Host()
    ex.load(_mission(_it(1, WP, n=3.0), _it(2, M.MAV_CMD_DO_SET_HOME, p1=0, n=-5.0, e=2.0),
                     _it(3, M.MAV_CMD_DO_FENCE_ENABLE, p1=1), _it(4, M.MAV_CMD_DO_LAND_START),
                     _it(5, M.MAV_CMD_DO_GRIPPER, p1=1, p2=1),
                     _it(6, M.MAV_CMD_NAV_PAYLOAD_PLACE), _it(7, WP)))
    ex.start()
    host.run(ex, 1.0)
    assert host.home == (-5.0, 2.0)
    assert host.fence == [1]
    assert "Item 5 DO_GRIPPER unsupported: skipped" in host.texts()
    assert "Item 6 NAV_PAYLOAD_PLACE unsupported: skipped" in host.texts()
    assert host.reached() == [1, 7]


def test_camera_trigger_distance_takes_an_image_every_so_many_metres():
    ex, host = MissionExecutor(), _Host()
    ex.load(_mission(_it(1, WP), _it(2, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST, p1=4.0),
                     _it(3, WP, n=20.0)))
    ex.start()
    host.run(ex, 0.02)
    host.air.at_goal = False
    host.run(ex, 0.02)  # the DO item runs on the tick after item 1 completes, here at 0, 0
    for k in range(1, 21):
        host.est.position_ned_m = (float(k), 0.0, -10.0)
        host.run(ex, 0.02)
    shots = [e for e in host.events if isinstance(e, ev.CameraTriggered)]
    assert [s.image for s in shots] == [1, 2, 3, 4, 5]
    assert [s.north_m for s in shots] == [4.0, 8.0, 12.0, 16.0, 20.0]


# -- refused at upload, with the reason -------------------------------------------------------

REFUSED = [
    (_it(1, M.MAV_CMD_DO_SET_SERVO, p1=0, p2=1500), M.MAV_MISSION_INVALID_PARAM1,
     "servo number must be a whole number 1..32, got 0"),
    (_it(1, M.MAV_CMD_DO_SET_SERVO, p1=9, p2=90000), M.MAV_MISSION_INVALID_PARAM2,
     "PWM must be 0 or 500..2500 us, got 90000"),
    (_it(1, M.MAV_CMD_CONDITION_YAW, p1=90, p3=3), M.MAV_MISSION_INVALID_PARAM3,
     "direction must be one of -1, 0, 1, got 3"),
    (_it(1, M.MAV_CMD_CONDITION_DELAY, p1=-5), M.MAV_MISSION_INVALID_PARAM1,
     "delay (s) must be >= 0, got -5"),
    (_it(1, WP, z=1e6), M.MAV_MISSION_INVALID_PARAM7, "altitude 1e+06 m is beyond ±83000 m"),
    (_it(1, WP, p1=math.inf), M.MAV_MISSION_INVALID_PARAM1, "param1 is infinite"),
    (_it(1, 60_000), M.MAV_MISSION_UNSUPPORTED, "no such MAV_CMD"),
    (_it(1, WP, frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT), M.MAV_MISSION_UNSUPPORTED_FRAME,
     "frame GLOBAL_TERRAIN_ALT_INT unsupported"),
]


@pytest.mark.parametrize(("item", "result", "reason"), REFUSED)
def test_a_malformed_item_is_refused_with_its_reason(item, result, reason):
    problem = item_problem(item, UPLOAD_COMMANDS, count=3)
    assert problem is not None
    assert (problem.result, problem.reason) == (result, reason)


def test_the_vehicle_stores_a_command_it_does_not_fly_and_names_a_bad_one():
    server = MissionServer(1, 1, UPLOAD_COMMANDS)
    gcs = Peer(255, 190)
    items = [_it(0, WP, z=0.0), _it(1, M.MAV_CMD_DO_GRIPPER, p1=1, p2=1),
             _it(2, M.MAV_CMD_DO_SET_SERVO, p1=0, p2=1500)]

    def send(msg):
        msg._header = type("H", (), {"srcSystem": gcs.system, "srcComponent": gcs.component})()
        return server.receive(msg, 0.0)

    send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    for item in items:
        replies = send(item.to_message(Peer(1, 1)))
    ack = replies[-1]
    assert ack.get_type() == "MISSION_ACK" and ack.type == M.MAV_MISSION_INVALID_PARAM1
    failed = [e for e in server.take_events() if isinstance(e, UploadFailed)]
    assert len(failed) == 1
    assert str(failed[0].reason) == ("item 2 DO_SET_SERVO: servo number must be a whole number "
                                     "1..32, got 0 (MAV_MISSION_INVALID_PARAM1)")
    assert server.items == ()  # nothing half-applied


# -- what the ground station hears, against the vehicle in lockstep ----------------------------

def _abs(seq: int, cmd: int, n: float = 0.0, e: float = 0.0, z: float = 0.0, **params):
    from world.geo import DEFAULT_HOME as H
    lat, lon, _ = H.ned_to_geodetic(n, e, 0.0)
    return MissionItem(seq, REL, cmd, x=round(lat * 1e7), y=round(lon * 1e7), z=z, **params)


GOOD = [_abs(0, WP), _abs(1, M.MAV_CMD_NAV_TAKEOFF, z=3.0), _abs(2, WP, -8.0, 0.0, 3.0),
        _abs(3, WP, -8.0, 4.0, 3.0), _abs(4, M.MAV_CMD_NAV_LAND, -8.0, 4.0)]


def test_a_refused_upload_names_the_item_and_the_old_mission_stays(lockstep):
    from gcs.errors import GcsError
    from gcs.vehicle import same_mission

    async def main(ls):
        vehicle = await ls.station.wait_vehicle()
        await vehicle.upload_mission(GOOD)
        bad = [*GOOD[:2], _abs(2, M.MAV_CMD_DO_SET_SERVO, param1=0, param2=1500)]
        with pytest.raises(GcsError) as info:
            await vehicle.upload_mission(bad)
        message = str(info.value)
        assert "\n" not in message
        assert message.startswith("vehicle 1: mission upload failed: vehicle refused the upload:"
                                  " MAV_MISSION_INVALID_PARAM1"), message
        assert "item 2 DO_SET_SERVO: servo number must be a whole number 1..32, got 0" in \
            message, message
        assert same_mission(await vehicle.download_mission(), GOOD)

    lockstep.run(main)


def test_a_running_mission_is_not_cleared(lockstep):
    from gcs.errors import GcsError
    from gcs.vehicle import same_mission
    from protocols.modes import Mode

    async def main(ls):
        vehicle = await ls.station.wait_vehicle()
        await vehicle.upload_mission(GOOD)
        await ls.station.sleep(5.0)  # the estimator settles, the GPS gets its fix
        await vehicle.set_mode(Mode.GUIDED)
        await vehicle.arm()
        await vehicle.mission_start()
        await vehicle.wait_for(lambda s: (s.mission_seq or 0) >= 2, 30.0, "item 2")
        with pytest.raises(GcsError) as info:
            await vehicle.clear_mission()
        assert "MAV_MISSION_DENIED" in str(info.value)
        assert "Mission clear refused: mission running" in str(info.value)
        assert same_mission(await vehicle.download_mission(), GOOD)
        await vehicle.wait_for(lambda s: s.mission_seq == 4, 60.0, "the landing item")

    lockstep.run(main)
