"""Telemetry: the MAVLink messages the vehicle streams, built from one snapshot of its state.

Pure functions: a ``Snapshot`` in, pymavlink messages out. Conventions (docs/design.md): the
vehicle presents as ArduCopter (MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_ARDUPILOTMEGA); altitude is
negative under water (ArduSub); BATTERY_STATUS id 0 is the aerial LiPo, id 1 the aquatic NiMH,
and SYS_STATUS reports the one powering the active system; water pressure is SCALED_PRESSURE2.

SYS_STATUS also carries two of ArduPilot's status bits: PREARM_CHECK (present; enabled unless
ARMING_CHECK is 0; healthy while armed or while the pre-arm checks pass) and GEOFENCE, from a
``FenceStatus`` through ``fence_bits``. MISSION_CURRENT counts as ArduPilot does: ``total``
leaves out home (so on the last item seq == total), 65535 with no mission.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from protocols.base import mavlink

M = mavlink

CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0, "official" release type

# The sensors the vehicle has, in SYS_STATUS bits.
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
           | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_SENSOR_BATTERY)


PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
GEOFENCE = M.MAV_SYS_STATUS_GEOFENCE
AUTO_MODES = (3, 102)  # AUTO, AQUA_AUTO: MISSION_CURRENT.mission_mode 1 ("in mission mode")


class FenceStatus(NamedTuple):
    """What a geofence tells SYS_STATUS (``Autopilot.fence_status``): ``present`` a fence is
    enabled or uploaded, ``enabled`` it is on, ``breached`` a boundary is crossed."""

    present: bool = False
    enabled: bool = False
    breached: bool = False


NO_FENCE = FenceStatus()


def fence_bits(fence: FenceStatus) -> tuple[int, int, int]:
    """SYS_STATUS (present, enabled, health) GEOFENCE bits, as ArduPilot's AC_Fence gives them:
    with no fence, present and enabled clear and health set (it is "not failed"), so MAVProxy's
    fence module, which says "fence breach" when the health bit clears, stays quiet."""
    present = GEOFENCE if fence.present else 0
    enabled = GEOFENCE if fence.present and fence.enabled else 0
    health = 0 if fence.present and fence.breached else GEOFENCE
    return present, enabled, health


class BatteryView(NamedTuple):
    """One battery as telemetry shows it."""

    voltage_v: float
    current_a: float
    consumed_mah: float
    remaining_pct: float
    cells: int
    chemistry: int  # MAV_BATTERY_TYPE
    function: int  # MAV_BATTERY_FUNCTION


class Snapshot(NamedTuple):
    """Everything telemetry needs at one instant. SI units unless named otherwise; NED.
    (A named tuple: one is made at most every 10 ms, and a frozen dataclass of this many
    fields cost a tenth of the endpoints' service.)"""

    time_boot_ms: int
    time_unix_usec: int
    armed: bool
    custom_mode: int
    system_status: int  # MAV_STATE
    landed_state: int  # MAV_LANDED_STATE
    medium: int
    # the estimate (what telemetry reports; the zenoh truth reports the truth)
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    euler_rad: tuple[float, float, float]
    rates_rad_s: tuple[float, float, float]
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    relative_alt_m: float  # above home; negative under water
    home_lat_deg: float
    home_lon_deg: float
    home_alt_amsl_m: float
    # GPS receiver
    gps_fix_type: int
    gps_satellites: int
    gps_lat_deg: float
    gps_lon_deg: float
    gps_alt_m: float
    gps_eph_m: float
    gps_epv_m: float
    gps_speed_m_s: float
    gps_course_deg: float
    # water pressure sensor
    water_pressure_pa: float
    water_temperature_c: float
    # power
    batteries: tuple[BatteryView, BatteryView]
    active_battery: int
    throttle_pct: float
    # mission
    mission_seq: int
    mission_total: int  # items on the vehicle, home included
    mission_state: int  # MISSION_STATE
    sensors_healthy: int = SENSORS
    prearm_enabled: bool = True  # ARMING_CHECK != 0
    prearm_healthy: bool = False  # armed, or the pre-arm checks pass
    fence: FenceStatus = NO_FENCE


def _i16(v: float) -> int:
    return max(-32768, min(32767, round(v)))


def _u16(v: float) -> int:
    return max(0, min(65535, round(v)))


def heartbeat(s: Snapshot) -> mavlink.MAVLink_message:
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if s.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                       s.custom_mode, s.system_status, 3)


def sys_status(s: Snapshot) -> mavlink.MAVLink_message:
    b = s.batteries[s.active_battery]
    f_present, f_enabled, f_health = fence_bits(s.fence)
    present = SENSORS | PREARM | f_present
    enabled = SENSORS | (PREARM if s.prearm_enabled else 0) | f_enabled
    health = s.sensors_healthy | (PREARM if s.prearm_healthy else 0) | f_health
    return M.MAVLink_sys_status_message(
        present, enabled, health, 100, _u16(b.voltage_v * 1000.0),
        _i16(b.current_a * 100.0), max(-1, min(100, round(b.remaining_pct))), 0, 0, 0, 0, 0, 0)


def attitude(s: Snapshot) -> mavlink.MAVLink_message:
    r, p, y = s.euler_rad
    return M.MAVLink_attitude_message(s.time_boot_ms, r, p, y, *s.rates_rad_s)


def global_position_int(s: Snapshot) -> mavlink.MAVLink_message:
    vn, ve, vd = s.velocity_ned_m_s
    hdg = math.degrees(s.euler_rad[2]) % 360.0
    return M.MAVLink_global_position_int_message(
        s.time_boot_ms, round(s.lat_deg * 1e7), round(s.lon_deg * 1e7),
        round(s.alt_amsl_m * 1000.0), round(s.relative_alt_m * 1000.0),
        _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0), _u16(hdg * 100.0) % 36000)


def local_position_ned(s: Snapshot) -> mavlink.MAVLink_message:
    return M.MAVLink_local_position_ned_message(s.time_boot_ms, *s.position_ned_m,
                                                *s.velocity_ned_m_s)


def vfr_hud(s: Snapshot) -> mavlink.MAVLink_message:
    vn, ve, vd = s.velocity_ned_m_s
    ground = math.hypot(vn, ve)
    heading = round(math.degrees(s.euler_rad[2])) % 360
    return M.MAVLink_vfr_hud_message(ground, ground, heading, _u16(s.throttle_pct),
                                     s.relative_alt_m, -vd)


def gps_raw_int(s: Snapshot) -> mavlink.MAVLink_message:
    fix = s.gps_fix_type >= 2
    return M.MAVLink_gps_raw_int_message(
        s.time_boot_ms * 1000, s.gps_fix_type,
        round(s.gps_lat_deg * 1e7) if fix else 0, round(s.gps_lon_deg * 1e7) if fix else 0,
        round(s.gps_alt_m * 1000.0) if fix else 0,
        _u16(s.gps_eph_m * 100.0) if fix else 65535, _u16(s.gps_epv_m * 100.0) if fix else 65535,
        _u16(s.gps_speed_m_s * 100.0) if fix else 65535,
        _u16(s.gps_course_deg * 100.0) % 36000 if fix else 65535, s.gps_satellites)


def battery_status(s: Snapshot, battery_id: int) -> mavlink.MAVLink_message:
    b = s.batteries[battery_id]
    cells = [_u16(b.voltage_v * 1000.0 / b.cells)] * b.cells + [65535] * (10 - b.cells)
    return M.MAVLink_battery_status_message(
        battery_id, b.function, b.chemistry, 32767, cells, _i16(b.current_a * 100.0),
        round(b.consumed_mah), -1, max(-1, min(100, round(b.remaining_pct))))


def extended_sys_state(s: Snapshot) -> mavlink.MAVLink_message:
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, s.landed_state)


def scaled_pressure2(s: Snapshot) -> mavlink.MAVLink_message:
    return M.MAVLink_scaled_pressure2_message(s.time_boot_ms, s.water_pressure_pa / 100.0, 0.0,
                                              round(s.water_temperature_c * 100.0))


def mission_total(items: int) -> int:
    """MISSION_CURRENT.total for ``items`` on the vehicle (home included): ArduPilot's count
    without home, 65535 with no mission at all (the message definition)."""
    return items - 1 if items > 0 else 0xFFFF


def mission_mode(custom_mode: int) -> int:
    """MISSION_CURRENT.mission_mode: 1 in a mode that flies the mission, else 0 (ArduPilot)."""
    return 1 if custom_mode in AUTO_MODES else 0


def mission_current(s: Snapshot) -> mavlink.MAVLink_message:
    return M.MAVLink_mission_current_message(s.mission_seq, mission_total(s.mission_total),
                                             s.mission_state, mission_mode(s.custom_mode))


def medium(s: Snapshot) -> mavlink.MAVLink_message:
    return M.MAVLink_named_value_int_message(s.time_boot_ms, b"MEDIUM", s.medium)


def system_time(s: Snapshot) -> mavlink.MAVLink_message:
    return M.MAVLink_system_time_message(s.time_unix_usec, s.time_boot_ms)


def home_position(s: Snapshot) -> mavlink.MAVLink_message:
    return M.MAVLink_home_position_message(
        round(s.home_lat_deg * 1e7), round(s.home_lon_deg * 1e7),
        round(s.home_alt_amsl_m * 1000.0), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
        s.time_boot_ms * 1000)


def gps_global_origin(lat_deg: float, lon_deg: float, alt_amsl_m: float,
                      time_unix_usec: int) -> mavlink.MAVLink_message:
    """Where the local NED frame (LOCAL_POSITION_NED) has its origin."""
    return M.MAVLink_gps_global_origin_message(round(lat_deg * 1e7), round(lon_deg * 1e7),
                                               round(alt_amsl_m * 1000.0), time_unix_usec)


def autopilot_version(system_id: int) -> mavlink.MAVLink_message:
    uid = 0x414D504800000000 | system_id  # "AMPH" and the system id
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5741, uid)


def build(msg_id: int, s: Snapshot) -> list[mavlink.MAVLink_message]:
    """The message(s) for ``msg_id`` (two BATTERY_STATUS, one per battery); [] if unknown."""
    if msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
        return [battery_status(s, 0), battery_status(s, 1)]
    builder = BUILDERS.get(msg_id)
    return [] if builder is None else [builder(s)]


BUILDERS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    M.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE2: scaled_pressure2,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    M.MAVLINK_MSG_ID_NAMED_VALUE_INT: medium,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
}
