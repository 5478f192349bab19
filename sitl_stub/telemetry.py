"""Telemetry messages built from a Vehicle's state, with ArduCopter's fields and units.

``build(msgid, sv, enc, t)`` returns a pymavlink message (not yet packed) or None. ``sv`` is the
server's per-vehicle record (a Vehicle plus its seeded noise and unix epoch), ``t`` the sim time
the state refers to. The stream groups of REQUEST_DATA_STREAM follow ArduCopter's.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mav

from swarm_mission.geo import to_e7

from .gps import horizontal_error

UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF

SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
           | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mav.MAV_SYS_STATUS_SENSOR_GPS
           | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | mav.MAV_SYS_STATUS_SENSOR_BATTERY | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_PREARM_CHECK)

CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)
FLIGHT_SW_VERSION = (4 << 24) | (7 << 16) | (0 << 8) | mav.FIRMWARE_VERSION_TYPE_DEV  # "ArduCopter V4.7.0-dev"

# REQUEST_DATA_STREAM groups (ArduCopter's GCS_Mavlink.cpp, reduced to what is simulated)
STREAM_GROUPS = {
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: (mav.MAVLINK_MSG_ID_SYS_STATUS, mav.MAVLINK_MSG_ID_GPS_RAW_INT,
                                          mav.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
                                          mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
    mav.MAV_DATA_STREAM_POSITION: (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    mav.MAV_DATA_STREAM_EXTRA1: (mav.MAVLINK_MSG_ID_ATTITUDE,),
    mav.MAV_DATA_STREAM_EXTRA2: (mav.MAVLINK_MSG_ID_VFR_HUD,),
    mav.MAV_DATA_STREAM_EXTRA3: (mav.MAVLINK_MSG_ID_SYSTEM_TIME, mav.MAVLINK_MSG_ID_BATTERY_STATUS,
                                 mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
}
ALL_STREAMED = tuple(m for group in STREAM_GROUPS.values() for m in group)


def noisy_geo(sv, t: float):
    """The reported (GPS/EKF) position: true position plus the GPS's horizontal error at this instant
    (``sitl_stub/gps.py``: ArduPilot SITL's slow wander by default), one error per instant."""
    v = sv.vehicle
    if sv.noise_t != t:
        sv.noise_t = t
        sv.noise = horizontal_error(v.sitl.gps_noise_model, v.sitl.gps_noise_m, v.uptime(t), sv.gps_rng)
        p = v.pos
        sv.noise_geo = v.frame.arena_to_geo(p[0] + sv.noise[0], p[1] + sv.noise[1], p[2])
        sv.noise_ned = v.frame.arena_to_ned(v.home_geo, p[0] + sv.noise[0], p[1] + sv.noise[1], p[2])
    return sv.noise_geo, sv.noise_ned


def heartbeat(sv, enc, t):
    v = sv.vehicle
    return enc.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, v.base_mode, v.mode,
                                v.system_status, 3)


def _ned_vel(v):
    return v.vel[1], v.vel[0], -v.vel[2]  # ENU -> NED (home and arena planes are parallel to < 1e-6)


def _heading_cdeg(v) -> int:
    return int(round(math.degrees(v.yaw) % 360.0 * 100)) % 36000


def global_position_int(sv, enc, t):
    v = sv.vehicle
    g, _ = noisy_geo(sv, t)
    vn, ve, vd = _ned_vel(v)
    return enc.global_position_int_encode(sv.boot_ms(t), to_e7(g.lat), to_e7(g.lon), int(round(g.alt * 1000)),
                                          int(round((g.alt - v.home_geo.alt) * 1000)), _c16(vn * 100),
                                          _c16(ve * 100), _c16(vd * 100), _heading_cdeg(v))


def local_position_ned(sv, enc, t):
    v = sv.vehicle
    _, (n, e, d) = noisy_geo(sv, t)
    vn, ve, vd = _ned_vel(v)
    return enc.local_position_ned_encode(sv.boot_ms(t), n, e, d, vn, ve, vd)


def gps_raw_int(sv, enc, t):
    v = sv.vehicle
    g, _ = noisy_geo(sv, t)
    vn, ve, _vd = _ned_vel(v)
    gs = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) % 360 * 100)) % 36000 if gs > 0.1 else UINT16_MAX
    sigma_mm = int(max(v.sitl.gps_noise_m, 0.01) * 1000)
    fix = mav.GPS_FIX_TYPE_3D_FIX if v.startup.gps_fix(v.uptime(t)) else mav.GPS_FIX_TYPE_NO_FIX
    return enc.gps_raw_int_encode(sv.unix_usec(t), fix, to_e7(g.lat), to_e7(g.lon),
                                  int(round(g.alt * 1000)), 70, 120, int(round(gs * 100)), cog, 16,
                                  int(round(g.alt * 1000)), sigma_mm, sigma_mm * 2, 100, 0)


def attitude(sv, enc, t):
    v = sv.vehicle
    c, s = math.cos(v.yaw), math.sin(v.yaw)
    a_fwd = v.acc[1] * c + v.acc[0] * s  # north/east accel into body forward/right
    a_right = -v.acc[1] * s + v.acc[0] * c
    pitch = -math.atan2(a_fwd, 9.80665)
    roll = math.atan2(a_right, 9.80665)
    return enc.attitude_encode(sv.boot_ms(t), roll, pitch, _wrap_pi(v.yaw), 0.0, 0.0, 0.0)


def vfr_hud(sv, enc, t):
    v = sv.vehicle
    g, _ = noisy_geo(sv, t)
    gs = math.hypot(v.vel[0], v.vel[1])
    flying = v.armed and not v.land_complete
    throttle = 50 if flying else (10 if v.armed else 0)
    return enc.vfr_hud_encode(gs, gs, int(round(math.degrees(v.yaw))) % 360, throttle, g.alt, v.vel[2])


def sys_status(sv, enc, t):
    v = sv.vehicle
    health = SENSORS if not v.dead else 0
    return enc.sys_status_encode(SENSORS, SENSORS, health, 150, int(v.battery_voltage() * 1000),
                                 int(v.current_a * 100), int(round(v.battery_remaining() * 100)), 0, 0, 0, 0, 0, 0)


def battery_status(sv, enc, t):
    v = sv.vehicle
    volts = [UINT16_MAX] * 10
    volts[0] = int(v.battery_voltage() * 1000)
    return enc.battery_status_encode(0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, INT16_MAX, volts,
                                     int(v.current_a * 100), int(v.consumed_mah), -1,
                                     int(round(v.battery_remaining() * 100)))


def extended_sys_state(sv, enc, t):
    return enc.extended_sys_state_encode(mav.MAV_VTOL_STATE_UNDEFINED, sv.vehicle.landed_state)


def home_position(sv, enc, t):
    v = sv.vehicle
    h = v.home_geo
    return enc.home_position_encode(to_e7(h.lat), to_e7(h.lon), int(round(h.alt * 1000)), 0.0, 0.0, 0.0,
                                    [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, sv.unix_usec(t))


def gps_global_origin(sv, enc, t):
    h = sv.vehicle.home_geo
    return enc.gps_global_origin_encode(to_e7(h.lat), to_e7(h.lon), int(round(h.alt * 1000)), sv.unix_usec(t))


def system_time(sv, enc, t):
    return enc.system_time_encode(sv.unix_usec(t), sv.boot_ms(t))


def ekf_status_report(sv, enc, t):
    """The EKF's solution flags (sitl_stub.startup): no horizontal position until it uses GPS."""
    v = sv.vehicle
    flags = v.startup.ekf_flags(v.uptime(t))
    ready = bool(flags & mav.EKF_POS_HORIZ_ABS)
    variance = 0.1 if ready else 1.0
    return enc.ekf_status_report_encode(flags, variance, variance, variance if ready else 0.0, 0.1, 0.0, 0.0)


def position_target_global_int(sv, enc, t):
    v = sv.vehicle
    g = v.frame.arena_to_geo(*v.target)
    mask = 0b110111111000 if v.submode in ("hold", "pos", "takeoff") else 0b110111000000
    tv = v.target_vel
    return enc.position_target_global_int_encode(sv.boot_ms(t), mav.MAV_FRAME_GLOBAL_INT, mask, to_e7(g.lat),
                                                 to_e7(g.lon), g.alt, tv[1], tv[0], -tv[2], 0.0, 0.0, 0.0,
                                                 v.target_yaw or 0.0, 0.0)


def autopilot_version(sv, enc, t):
    sysid = sv.vehicle.sysid
    return enc.autopilot_version_encode(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, list(b"5aa5sitl"), [0] * 8, [0] * 8,
                                        0x1209, 0x5740, 0x51715700 + sysid)


BUILDERS = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    mav.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mav.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mav.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    mav.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    mav.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    mav.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: position_target_global_int,
    mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT: ekf_status_report,
    mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}
STREAMABLE = set(BUILDERS) - {mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION}


def build(msgid: int, sv, enc, t: float):
    fn = BUILDERS.get(msgid)
    return fn(sv, enc, t) if fn is not None else None


def _c16(x: float) -> int:
    return max(-32768, min(32767, int(round(x))))


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
