"""What the emulated Rover puts on the wire: one builder per MAVLink message it sends.

Each builder takes a :class:`Snapshot` (the autopilot's state, frozen once per tick, or at the
moment of an event reply) and returns a message, or None when ArduPilot would send nothing
(e.g. LOCAL_POSITION_NED before the EKF has an origin). Builders read nothing else, so what a
message says depends only on that snapshot. Field contents follow GCS_Common.cpp; timestamps
are the autopilot's boot clock (sim time since its last boot).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav

from ..planner.geometry import wrap_pi
from ..scenario import GeoOrigin
from .location import ne_to_latlon
from .mode_numbers import AUTO, AUTOPILOT_MODES, HOLD, INITIALISING, MANUAL_INPUT
from .nav import Estimate
from .params import ParamTable

__all__ = ["Snapshot", "MAKERS", "heartbeat", "home_position", "mission_current",
           "autopilot_version", "gps_global_origin", "param_value"]


@dataclass(frozen=True)
class Snapshot:
    """What telemetry may know of the autopilot at one instant."""

    t_us: int  # sim time
    uptime_us: int  # since the last boot
    sysid: int
    mode: int
    armed: bool
    failsafe_active: bool
    position_ready: bool  # the EKF has an origin and a position
    prearm_ok: bool  # no pre-arm check fails
    stick_mixing: bool
    boat: bool  # FRAME_CLASS 2
    fence_enabled: bool
    est: Estimate  # the EKF view
    yaw_rate: float  # true yaw rate, rad/s (the gyro)
    gps_ne: tuple[float, float]  # raw GPS position (lagged truth + error + noise)
    gps_vel: tuple[float, float]  # raw GPS velocity (truth + noise)
    gps_sigma_m: float
    origin: GeoOrigin  # EKF origin
    home: GeoOrigin
    home_ne: tuple[float, float]
    desired_location: tuple[float, float] | None  # local n, e
    u_des: float  # navigation outputs, m/s and rad/s
    r_des: float
    nav_bearing: float
    wp_bearing: float
    wp_dist: float
    xtrack: float
    u_max: float  # plant limits the outputs are scaled by
    r_max: float  # rad/s
    mission_count: int  # stored items, home included
    mission_seq: int  # AUTO's current navigation command (0: none loaded)
    mission_state: int  # MISSION_STATE

    @property
    def time_boot_ms(self) -> int:
        return (self.uptime_us // 1000) & 0xFFFFFFFF

    def ne_latlon(self, n: float, e: float) -> tuple[float, float]:
        return ne_to_latlon(self.origin, n, e)

# POSITION_TARGET_GLOBAL_INT echo: position only (every other field flagged ignored)
_TARGET_TYPE_MASK = 0xFFFF & ~(mav.POSITION_TARGET_TYPEMASK_X_IGNORE
                               | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
                               | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE
                               | mav.POSITION_TARGET_TYPEMASK_FORCE_SET)
_GYRO, _ACCEL = mav.MAV_SYS_STATUS_SENSOR_3D_GYRO, mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
_MAG, _BARO = mav.MAV_SYS_STATUS_SENSOR_3D_MAG, mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
_GPS, _MOTORS = mav.MAV_SYS_STATUS_SENSOR_GPS, mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
_FENCE, _AHRS = mav.MAV_SYS_STATUS_GEOFENCE, mav.MAV_SYS_STATUS_AHRS
_LOGGING, _BATTERY = mav.MAV_SYS_STATUS_LOGGING, mav.MAV_SYS_STATUS_SENSOR_BATTERY
_PREARM = mav.MAV_SYS_STATUS_PREARM_CHECK
# AUTOPILOT_VERSION: Rover 4.6.0 official; capabilities as GCS_MAVLINK::capabilities() minus FTP
_FW_VERSION = (4 << 24) | (6 << 16) | (0 << 8) | mav.FIRMWARE_VERSION_TYPE_OFFICIAL
_CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                 | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                 | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                 | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                 | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                 | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                 | mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
# MISSION_CURRENT.mission_mode (no enum in the dialect): ArduPilot sends 1 in a mode that runs
# the mission (current_mode_requires_mission()), else 0, never MAVLink's 2 ("suspended")
_MISSION_MODE_AUTO, _MISSION_MODE_OTHER = 1, 0
_MAVLINK_VERSION = 3  # HEARTBEAT.mavlink_version, as every MAVLink 2 stack sends
_UNIX_EPOCH_US = 1_735_689_600_000_000  # 2025-01-01: SYSTEM_TIME is sim time from a fixed date


def heartbeat(snap: Snapshot) -> mav.MAVLink_message:
    m = snap.mode
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if m in MANUAL_INPUT or (snap.stick_mixing and m != INITIALISING):
        base |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if m in AUTOPILOT_MODES:
        base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
    if snap.armed and m != INITIALISING:
        base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    if snap.failsafe_active:
        status = mav.MAV_STATE_CRITICAL
    elif m == INITIALISING:
        status = mav.MAV_STATE_CALIBRATING
    elif m == HOLD:
        status = mav.MAV_STATE_STANDBY
    else:
        status = mav.MAV_STATE_ACTIVE
    mav_type = mav.MAV_TYPE_SURFACE_BOAT if snap.boat else mav.MAV_TYPE_GROUND_ROVER
    return mav.MAVLink_heartbeat_message(mav_type, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, m, status,
                                         _MAVLINK_VERSION)


def sys_status(snap: Snapshot) -> mav.MAVLink_message:
    present = _GYRO | _ACCEL | _MAG | _BARO | _GPS | _MOTORS | _AHRS | _LOGGING | _BATTERY \
        | _PREARM | _FENCE
    enabled = present & ~_FENCE
    if snap.fence_enabled:
        enabled |= _FENCE
    health = present
    if not snap.position_ready:
        health &= ~(_GPS | _AHRS)
    if not snap.prearm_ok:
        health &= ~_PREARM
    return mav.MAVLink_sys_status_message(present, enabled, health, 100, 12600, 0, 100,
                                          0, 0, 0, 0, 0, 0, 0, 0, 0)


def global_position_int(snap: Snapshot) -> mav.MAVLink_message:
    est = snap.est
    lat, lon = snap.ne_latlon(est.n, est.e)
    alt_mm = round(snap.origin.alt * 1000)
    return mav.MAVLink_global_position_int_message(
        snap.time_boot_ms, round(lat * 1e7), round(lon * 1e7), alt_mm,
        alt_mm - round(snap.home.alt * 1000), _i16(est.vn * 100), _i16(est.ve * 100), 0,
        round(math.degrees(est.psi) * 100) % 36000)


def local_position_ned(snap: Snapshot) -> mav.MAVLink_message | None:
    if not snap.position_ready:
        return None  # no relative position yet: ArduPilot sends nothing
    est = snap.est
    return mav.MAVLink_local_position_ned_message(snap.time_boot_ms, est.n, est.e, 0.0,
                                                  est.vn, est.ve, 0.0)


def attitude(snap: Snapshot) -> mav.MAVLink_message:
    return mav.MAVLink_attitude_message(snap.time_boot_ms, 0.0, 0.0, wrap_pi(snap.est.psi),
                                        0.0, 0.0, snap.yaw_rate)


def vfr_hud(snap: Snapshot) -> mav.MAVLink_message:
    est = snap.est
    gs = est.speed
    throttle = min(round(abs(snap.u_des) / snap.u_max * 100), 100)
    return mav.MAVLink_vfr_hud_message(gs, gs, round(math.degrees(est.psi)) % 360,
                                       throttle, snap.origin.alt, 0.0)


def gps_raw_int(snap: Snapshot) -> mav.MAVLink_message:
    lat, lon = snap.ne_latlon(*snap.gps_ne)
    vn, ve = snap.gps_vel
    speed = math.hypot(vn, ve)
    cog = round(math.degrees(math.atan2(ve, vn)) * 100) % 36000 if speed > 0.1 else 0
    ready = snap.position_ready
    return mav.MAVLink_gps_raw_int_message(
        snap.uptime_us, mav.GPS_FIX_TYPE_3D_FIX if ready else mav.GPS_FIX_TYPE_NO_FIX,
        round(lat * 1e7), round(lon * 1e7), round(snap.origin.alt * 1000), 121, 200,
        round(speed * 100), cog,
        10 if ready else 0, 0, round(max(snap.gps_sigma_m, 0.3) * 1000), 500, 50, 0, 0)


def home_position(snap: Snapshot) -> mav.MAVLink_message:
    hn, he = snap.home_ne
    return mav.MAVLink_home_position_message(
        round(snap.home.lat * 1e7), round(snap.home.lon * 1e7), round(snap.home.alt * 1000),
        hn, he, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, snap.uptime_us)


def gps_global_origin(snap: Snapshot) -> mav.MAVLink_message:
    return mav.MAVLink_gps_global_origin_message(
        round(snap.origin.lat * 1e7), round(snap.origin.lon * 1e7),
        round(snap.origin.alt * 1000), snap.uptime_us)


def position_target(snap: Snapshot) -> mav.MAVLink_message | None:
    loc = snap.desired_location
    if loc is None:
        return None
    lat, lon = snap.ne_latlon(*loc)
    return mav.MAVLink_position_target_global_int_message(
        snap.time_boot_ms, 0, _TARGET_TYPE_MASK, round(lat * 1e7), round(lon * 1e7),
        snap.origin.alt, 0, 0, 0, 0, 0, 0, 0, 0)


def nav_controller_output(snap: Snapshot) -> mav.MAVLink_message | None:
    if snap.mode not in AUTOPILOT_MODES:
        return None
    return mav.MAVLink_nav_controller_output_message(
        0.0, 0.0, _i16(math.degrees(snap.nav_bearing)), _i16(math.degrees(snap.wp_bearing)),
        min(round(snap.wp_dist), 65535), 0.0, 0.0, snap.xtrack)


def mission_current(snap: Snapshot, seq: int | None = None) -> mav.MAVLink_message:
    """GCS_MAVLINK::send_mission_current(): ``seq`` overrides the current item (the echo of
    MISSION_SET_CURRENT); total excludes home."""
    count = snap.mission_count
    if seq is None:
        seq = snap.mission_seq if count > 1 else 0
    return mav.MAVLink_mission_current_message(
        seq, max(count - 1, 0), snap.mission_state,
        _MISSION_MODE_AUTO if snap.mode == AUTO else _MISSION_MODE_OTHER)


def servo_output_raw(snap: Snapshot) -> mav.MAVLink_message:
    steer, thr = outputs(snap)
    return mav.MAVLink_servo_output_raw_message(
        snap.uptime_us & 0xFFFFFFFF, 0, 1500 + round(500 * steer), 0,
        1500 + round(500 * thr),
        0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)


def rc_channels(snap: Snapshot) -> mav.MAVLink_message:
    return mav.MAVLink_rc_channels_message(snap.time_boot_ms, 0, *([65535] * 18), 255)


def rc_channels_scaled(snap: Snapshot) -> mav.MAVLink_message:
    steer, thr = outputs(snap)
    return mav.MAVLink_rc_channels_scaled_message(
        snap.time_boot_ms, 0, round(10000 * steer), -1, round(10000 * thr), -1, -1, -1, -1,
        -1, 255)


def outputs(snap: Snapshot) -> tuple[float, float]:
    """Normalised steering and throttle (-1..1) as the motors library would show them."""
    if not snap.armed:
        return 0.0, 0.0
    steer = max(-1.0, min(1.0, snap.r_des / snap.r_max))
    thr = max(-1.0, min(1.0, snap.u_des / snap.u_max))
    return steer, thr


def system_time(snap: Snapshot) -> mav.MAVLink_message:
    return mav.MAVLink_system_time_message(_UNIX_EPOCH_US + snap.t_us, snap.time_boot_ms)


def ekf_status(snap: Snapshot) -> mav.MAVLink_message:
    flags = _EKF_FLAGS_POSITION if snap.position_ready else mav.EKF_ATTITUDE
    return mav.MAVLink_ekf_status_report_message(flags, 0.01, 0.01, 0.01, 0.01, 0.0, 0.0)


def fence_status(snap: Snapshot) -> mav.MAVLink_message | None:
    if not snap.fence_enabled:
        return None
    return mav.MAVLink_fence_status_message(0, 0, 0, 0, 0)


def extended_sys_state(snap: Snapshot) -> mav.MAVLink_message:
    return mav.MAVLink_extended_sys_state_message(0, 0)


def battery_status(snap: Snapshot) -> mav.MAVLink_message:
    return mav.MAVLink_battery_status_message(
        0, 0, 0, 32767, [12600] + [65535] * 9, 0, -1, -1, 100, 0, 0, [0] * 4, 0, 0)


def autopilot_version(snap: Snapshot) -> mav.MAVLink_message:
    return mav.MAVLink_autopilot_version_message(
        _CAPABILITIES, _FW_VERSION, 0, 0, 0, list(b"usvmock0"), [0] * 8, [0] * 8, 0, 0,
        snap.sysid, [0] * 18)


def param_value(params: ParamTable, name: str, index: int) -> mav.MAVLink_message:
    return mav.MAVLink_param_value_message(name.encode(), params[name], params.type_of(name),
                                           len(params), index)


_EKF_FLAGS_POSITION = (mav.EKF_ATTITUDE | mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT
                       | mav.EKF_POS_HORIZ_REL | mav.EKF_POS_HORIZ_ABS | mav.EKF_POS_VERT_ABS
                       | mav.EKF_PRED_POS_HORIZ_REL | mav.EKF_PRED_POS_HORIZ_ABS)


def _i16(v: float) -> int:
    return max(-32768, min(32767, round(v)))


MAKERS: dict[int, Callable[[Snapshot], mav.MAVLink_message | None]] = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    mav.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mav.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    mav.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mav.MAVLINK_MSG_ID_RC_CHANNELS_SCALED: rc_channels_scaled,
    mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    mav.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin,
    mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: nav_controller_output,
    mav.MAVLINK_MSG_ID_RC_CHANNELS: rc_channels,
    mav.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    mav.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: position_target,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
    mav.MAVLINK_MSG_ID_FENCE_STATUS: fence_status,
    mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT: ekf_status,
    mav.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
}
