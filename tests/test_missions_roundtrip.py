"""WPL → .plan → TOML → WPL keeps every item: its command, frame, parameters, position and
autocontinue (the current flag aside; home keeps its position and altitude), for generated
missions of every command the vehicle flies and more, DO_JUMPs included, targets and all."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_sim.autopilot.mission import SUPPORTED_COMMANDS
from missions import convert_file, dumps_wpl, mission_items
from protocols.base import mavlink as mav
from protocols.mission import MissionItem

HOME_X, HOME_Y = 517463000, -12585000
#: every command the executor flies or runs, and some it skips or the dialect lacks
COMMANDS = sorted(SUPPORTED_COMMANDS | {mav.MAV_CMD_DO_GRIPPER, mav.MAV_CMD_NAV_VTOL_TAKEOFF,
                                        mav.MAV_CMD_DO_MOUNT_CONTROL,
                                        mav.MAV_CMD_NAV_LOITER_TO_ALT, 31000})
FRAMES = [mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_MISSION, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
          mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
          mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, mav.MAV_FRAME_LOCAL_NED]

_param = st.one_of(st.sampled_from([0.0, 1.0, -1.0, 2.0, 5.0, 0.5, 1500.0, float("nan")]),
                   st.floats(-1e4, 1e4, width=32))
_z = st.one_of(st.sampled_from([0.0, 10.0, -1.0, -2.5, 1.5, 584.0, float("nan")]),
               st.floats(-100.0, 700.0, width=32))


@st.composite
def _item(draw: st.DrawFn, seq: int, count: int) -> MissionItem:
    command = draw(st.sampled_from(COMMANDS))
    frame = draw(st.sampled_from(FRAMES))
    here = draw(st.booleans())
    x = 0 if here else HOME_X + draw(st.integers(-20_000, 20_000))
    y = 0 if here else HOME_Y + draw(st.integers(-20_000, 20_000))
    p = [draw(_param) for _ in range(4)]
    if command == mav.MAV_CMD_DO_JUMP:
        p[0] = float(draw(st.integers(0, count)))  # a target, or none
        p[1] = float(draw(st.integers(-1, 5)))
    if command == mav.MAV_CMD_DO_CHANGE_SPEED and draw(st.booleans()):
        # as to_missions writes one (so the leading ones become the phase's speeds)
        frame, x, y = mav.MAV_FRAME_MISSION, 0, 0
        p = [float(draw(st.integers(0, 3))), draw(st.sampled_from([0.5, 1.0, 3.0])), -1.0, 0.0]
    return MissionItem(seq=seq, frame=frame, command=command, param1=p[0], param2=p[1],
                       param3=p[2], param4=p[3], x=x, y=y, z=draw(_z),
                       autocontinue=draw(st.sampled_from([1, 1, 1, 0])))


@st.composite
def missions(draw: st.DrawFn) -> tuple[MissionItem, ...]:
    count = draw(st.integers(1, 14))
    home = MissionItem(seq=0, frame=mav.MAV_FRAME_GLOBAL, command=mav.MAV_CMD_NAV_WAYPOINT,
                       x=HOME_X, y=HOME_Y, z=draw(st.sampled_from([0.0, 56.0, 584.1])))
    return (home, *(draw(_item(k, count)) for k in range(1, count)))


def _same(a: tuple[MissionItem, ...], b: tuple[MissionItem, ...]) -> None:
    assert len(a) == len(b)
    assert (a[0].x, a[0].y, a[0].z) == (b[0].x, b[0].y, b[0].z)
    assert [replace(i, current=0) for i in a[1:]] == [replace(i, current=0) for i in b[1:]]


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(items=missions(), medium=st.sampled_from([None, "aerial", "aquatic"]),
       local=st.booleans())
def test_wpl_plan_toml_wpl_keeps_every_item(tmp_path: Path, items: tuple[MissionItem, ...],
                                            medium: str | None, local: bool) -> None:
    from missions import Domain

    src = tmp_path / "m.txt"
    src.write_text(dumps_wpl(items))
    chosen = Domain(medium) if medium else None
    convert_file(src, tmp_path / "m.plan", medium=chosen)
    convert_file(tmp_path / "m.plan", tmp_path / "m.toml", medium=chosen, local=local)
    convert_file(tmp_path / "m.toml", tmp_path / "back.waypoints")
    read = mission_items(src)  # (relative altitude in the file's frame 3 is frame 6 read)
    assert [i.command for i in read] == [i.command for i in items]
    _same(mission_items(tmp_path / "back.waypoints"), read)
    _same(mission_items(tmp_path / "m.plan"), read)
