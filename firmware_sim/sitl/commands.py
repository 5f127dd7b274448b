"""MAV_CMD dispatch: COMMAND_LONG / COMMAND_INT requests onto the autopilot and the endpoint.

One table maps each supported command to its handler. Commands not in it are answered
MAV_RESULT_UNSUPPORTED; parameters that are NaN or out of range where a value is needed are
refused (DENIED) with the reason.

Positional commands honour COMMAND_INT's frame as ArduCopter does (``autopilot.targets``):
MAV_FRAME_GLOBAL(_INT) altitudes are AMSL, GLOBAL_RELATIVE_ALT(_INT) above home, the terrain
frames are refused (FAILED: no terrain data), others DENIED. COMMAND_LONG has no frame:
NAV_TAKEOFF's altitude is above home (ArduCopter's ``mav_frame_for_command_long``), and
DO_REPOSITION, a command that carries a location but no frame, is answered
MAV_RESULT_COMMAND_INT_ONLY, as ArduCopter answers it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from firmware_sim.autopilot.targets import (
    TargetError,
    altitude_above_home,
    command_lat_lon,
)
from firmware_sim.sitl.streams import IntervalRefusedError
from protocols.base import mavlink
from protocols.command import CommandOutcome, CommandRequest
from protocols.vocabulary import FORCE_MAGIC

if TYPE_CHECKING:
    from firmware_sim.sitl.endpoint import MavEndpoint
    from firmware_sim.sitl.vehicle import Sitl

M = mavlink

Handler = Callable[["Sitl", "MavEndpoint", CommandRequest, float], CommandOutcome]


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _arm(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float) -> CommandOutcome:
    arm, force = req.param(1), req.param(2)
    if arm not in (0.0, 1.0):
        return CommandOutcome.denied(f"arm/disarm: param1 must be 0 or 1, got {arm:g}")
    forced = force == FORCE_MAGIC
    ap = sitl.autopilot
    return ap.arm(now, force=forced) if arm == 1.0 else ap.disarm(now, force=forced)


def _refusal(what: str, exc: TargetError) -> CommandOutcome:
    return CommandOutcome(exc.result, reason=f"{what}: {exc}")


def _relative_alt(sitl: Sitl, req: CommandRequest) -> float:
    """Param 7 as an altitude above home: COMMAND_INT by its frame, COMMAND_LONG above home
    (``TargetError`` for a frame that is not honoured)."""
    z = req.param(7)
    if not req.is_int:
        return z
    if req.frame is None:  # a COMMAND_INT always has one
        raise ValueError(f"{req.name}: COMMAND_INT request without a frame")
    return altitude_above_home(int(req.frame), z, sitl.home.alt_m)


def _takeoff(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float) -> CommandOutcome:
    try:
        alt = _relative_alt(sitl, req)
    except TargetError as exc:
        return _refusal("takeoff", exc)
    if not math.isfinite(alt) or not 0.5 <= alt <= 100.0:
        return CommandOutcome.denied(f"takeoff: altitude {alt:g} m is not within 0.5-100 m")
    return sitl.autopilot.takeoff(alt, now)


def _land(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float) -> CommandOutcome:
    return sitl.autopilot.land(now)


def _rtl(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float) -> CommandOutcome:
    return sitl.autopilot.rtl(now)


def _set_mode(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float) -> CommandOutcome:
    base, custom = req.param(1), req.param(2)
    if not _finite(base, custom) or not int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return CommandOutcome.denied("set mode: only custom modes (base mode flag 1) exist")
    return sitl.autopilot.set_mode(int(custom), now)


def _mission_start(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float
                   ) -> CommandOutcome:
    first, last = req.param(1), req.param(2)
    first_i = int(first) if math.isfinite(first) and first > 0 else None
    last_i = int(last) if math.isfinite(last) and last > 0 else None
    return sitl.autopilot.start_mission(now, first=first_i, last=last_i)


def _reposition(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float) -> CommandOutcome:
    """DO_REPOSITION (COMMAND_INT only): x, y INT32_MAX mean here, z NaN the current height;
    param2 bit 0 (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) switches to the guided mode first.
    Ground speed (param1) and yaw (param4) are ignored, as ArduCopter ignores them."""
    if not req.is_int:
        return CommandOutcome(M.MAV_RESULT_COMMAND_INT_ONLY,
                              reason="reposition: send it as COMMAND_INT (a frame)")
    try:
        alt = _relative_alt(sitl, req)  # the frame first: x, y mean nothing in another
        if req.x is None or req.y is None:  # a COMMAND_INT always has them
            raise ValueError(f"{req.name}: COMMAND_INT request without x, y")
        lat, lon = command_lat_lon(int(req.x), int(req.y))
    except TargetError as exc:
        return _refusal("reposition", exc)
    flags = req.param(2)
    change_mode = math.isfinite(flags) and 0 <= flags < 2**24 and \
        int(flags) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE != 0
    return sitl.autopilot.reposition(lat, lon, alt, now, change_mode=change_mode)


def _change_speed(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float
                  ) -> CommandOutcome:
    """DO_CHANGE_SPEED: param1 speed type, param2 m/s (``autopilot.speeds``)."""
    return sitl.autopilot.change_speed(req.param(2), now, speed_type=req.param(1))


def _set_mission_current(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float
                         ) -> CommandOutcome:
    seq = req.param(1)
    if not math.isfinite(seq) or seq < 0 or seq != int(seq):
        return CommandOutcome.denied(f"set mission current: {seq:g} is not an item number")
    if not sitl.set_mission_current(int(seq), now):
        return CommandOutcome.denied(f"set mission current: no item {int(seq)}")
    return CommandOutcome.accepted()


def _set_message_interval(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float
                          ) -> CommandOutcome:
    msg_id, interval_us = req.param(1), req.param(2)
    if not _finite(msg_id, interval_us) or msg_id < 0 or msg_id != int(msg_id):
        return CommandOutcome.denied("set message interval: bad message id or interval")
    try:
        if interval_us == 0:
            ok = ep.streams.reset(int(msg_id), now)
        elif interval_us < 0:
            ok = ep.streams.set_interval(int(msg_id), None, now)
        else:
            ok = ep.streams.set_interval(int(msg_id), interval_us / 1e6, now)
    except IntervalRefusedError as exc:  # the link cannot carry it (streams.min_interval_s)
        return CommandOutcome.denied(f"interval {exc}")
    if not ok:
        return CommandOutcome.denied(f"set message interval: message {int(msg_id)} is not "
                                     "streamed by this vehicle")
    return CommandOutcome.accepted()


def _request_message(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float
                     ) -> CommandOutcome:
    msg_id = req.param(1)
    if not math.isfinite(msg_id) or msg_id < 0 or msg_id != int(msg_id):
        return CommandOutcome.denied("request message: bad message id")
    msgs = sitl.message_now(int(msg_id))
    if not msgs:
        return CommandOutcome.denied(f"request message: message {int(msg_id)} is not "
                                     "available")
    sitl.queue(ep, msgs)
    return CommandOutcome.accepted()


def _autopilot_capabilities(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float
                            ) -> CommandOutcome:
    sitl.queue(ep, sitl.message_now(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
    return CommandOutcome.accepted()


def _fence_enable(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float
                  ) -> CommandOutcome:
    setting = req.param(1)
    if setting not in (0.0, 1.0, 2.0):
        return CommandOutcome.denied(f"fence enable: param1 must be 0, 1 or 2, got {setting:g}")
    sitl.autopilot.fence_enable(int(setting))
    return CommandOutcome.accepted()


def _get_home_position(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float
                       ) -> CommandOutcome:
    # As ArduPilot: HOME_POSITION and GPS_GLOBAL_ORIGIN, then ACCEPTED (MAVProxy asks on
    # connect). Home is always known here: the configured one until the first arming.
    sitl.queue(ep, sitl.message_now(M.MAVLINK_MSG_ID_HOME_POSITION)
               + sitl.message_now(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN))
    return CommandOutcome.accepted()


HANDLERS: dict[int, Handler] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: _arm,
    M.MAV_CMD_NAV_TAKEOFF: _takeoff,
    M.MAV_CMD_NAV_LAND: _land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    M.MAV_CMD_DO_SET_MODE: _set_mode,
    M.MAV_CMD_MISSION_START: _mission_start,
    M.MAV_CMD_DO_REPOSITION: _reposition,
    M.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _autopilot_capabilities,
    M.MAV_CMD_DO_FENCE_ENABLE: _fence_enable,
    M.MAV_CMD_GET_HOME_POSITION: _get_home_position,
}


def dispatch(sitl: Sitl, ep: MavEndpoint, req: CommandRequest, now: float) -> CommandOutcome:
    """Run the handler for ``req``; UNSUPPORTED (with the reason) when there is none."""
    handler = HANDLERS.get(req.command)
    if handler is None:
        return CommandOutcome.unsupported(f"{req.name} is not supported by this vehicle")
    return handler(sitl, ep, req, now)
