"""GUIDED (Rover/mode_guided.cpp and its GCS_MAVLink_Rover.cpp handlers): position, velocity,
heading and turn-rate targets from SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET, DO_REPOSITION
and MISSION_ITEM(current=2) gotos, the sub-mode they select and its 3 s target timeout.
A mixin of :class:`~usv_guidance.sim.autopilot.Autopilot`."""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav

from ..planner.geometry import wrap_pi
from .gcs import ACCEPTED, DENIED, FAILED, INFO, WARNING, Msg, mission_ack
from .location import valid_latlon
from .mission import GLOBAL_FRAMES
from .mode_numbers import GUIDED
from .nav import Estimate, NavLimits

__all__ = ["GuidedMixin", "GuidedState"]

_BODY_FRAMES = {mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED}
_LOCAL_FRAMES = {mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_OFFSET_NED, *_BODY_FRAMES}
# SET_POSITION_TARGET type_mask groups as Rover tests them
_POS_IGNORE = mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
_VEL_IGNORE = mav.POSITION_TARGET_TYPEMASK_VX_IGNORE | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
_ACC_IGNORE = mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
_YAW_IGNORE = mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE
_RATE_IGNORE = mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE


@dataclass
class GuidedState:
    """GUIDED sub-mode state (mode_guided.cpp)."""

    sub: str = "stop"  # wp | loiter | heading | rate | stop
    heading: float = 0.0  # rad
    rate: float = 0.0  # rad/s
    speed: float = 0.0  # m/s, signed
    target_time_us: int = 0
    have_target: bool = False  # heading/rate target not yet timed out
    notify: bool = False  # send MISSION_ITEM_REACHED(0) on arrival


class GuidedMixin:
    """The GUIDED targets and sub-modes."""

    def _run_guided(self, est: Estimate, lim: NavLimits) -> None:
        g = self.guided
        if g.sub in ("heading", "rate") and g.have_target and (
            self.t_us - g.target_time_us > self._guided_timeout_us()
        ):
            timeout = self._guided_timeout_us() / 1e6
            self.send_text(WARNING, f"target not received last {timeout:.1f} secs, stopping")
            g.have_target = False
        if g.sub == "wp":
            if self.navigate(est, lim):
                if g.notify:
                    g.notify = False
                    self.broadcast(mav.MAVLink_mission_item_reached_message(0))
                self.start_loiter()
        elif g.sub in ("heading", "rate"):
            if not g.have_target:
                self.start_loiter()
                self.loiter(est, lim)
            elif g.sub == "heading":
                self.nav.update_heading(g.heading, g.speed, est, lim)
            else:
                self.nav.update_rate(g.rate, g.speed, est, lim)
        elif g.sub == "loiter":
            self.loiter(est, lim)
        else:
            self.nav.update_stop(est, lim)

    def _guided_timeout_us(self) -> int:
        return int(max(self.params["GUID_TIMEOUT"], 0.1) * 1e6)


    def _cmd_reposition(self, msg: Msg, link_id: int, is_int: bool) -> int:
        """handle_command_int_do_reposition() (GCS_MAVLink_Rover.cpp)."""
        change_mode = int(msg.param2) & 1
        if self.mode != GUIDED and not change_mode:
            return DENIED
        if not valid_latlon(msg.x, msg.y) or (msg.x == 0 and msg.y == 0):
            return DENIED
        if msg.frame not in GLOBAL_FRAMES or not math.isfinite(msg.z) or abs(msg.z) > 1e7:
            return DENIED
        if self.mode != GUIDED and not self.set_mode(GUIDED):
            return FAILED
        if msg.param1 > 0 and not self.set_desired_speed(msg.param1):
            return FAILED
        return ACCEPTED if self.set_destination(self._latlon_ne(msg.x, msg.y)) else FAILED


    def _on_position_target(self, msg: Msg, link_id: int) -> None:
        """handle_set_position_target_local_ned() / _global_int(): silent drops."""
        if self.mode != GUIDED:
            return
        local = msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        frame = msg.coordinate_frame
        if local and (not self.position_ready or frame not in _LOCAL_FRAMES):
            return
        if not local and frame not in GLOBAL_FRAMES:
            return
        mask = msg.type_mask
        pos_used = not mask & _POS_IGNORE
        if not _finite_used(msg, mask, local):
            return  # the mock drops NaN/inf where it would use them (Rover's maths would not)
        dest = (self.est.n, self.est.e)
        if pos_used:
            if local:
                dest = self._local_target(frame, msg.x, msg.y)
            elif valid_latlon(msg.lat_int, msg.lon_int):
                dest = self._latlon_ne(msg.lat_int, msg.lon_int)
            else:
                return
        if mask & _ACC_IGNORE == 0:
            self.send_text(INFO, f"Ignoring {msg.get_type()}; set ACC_IGNORE in mask")
            return
        if pos_used:
            self.set_destination(dest)  # position wins; velocity and yaw are not used
        else:
            self._velocity_yaw_target(msg, local and frame in _BODY_FRAMES)

    def _velocity_yaw_target(self, msg: Msg, body: bool) -> None:
        """The no-position branches, in Rover's order; yaw AND yaw rate together do nothing."""
        mask = msg.type_mask
        vel_used = not mask & _VEL_IGNORE
        yaw_used = not mask & _YAW_IGNORE
        rate_used = not mask & _RATE_IGNORE
        yaw0 = self.est.psi if body else 0.0
        speed, heading = 0.0, 0.0
        if vel_used:
            speed = min(math.hypot(msg.vx, msg.vy), self.params["WP_SPEED"])
            heading = math.atan2(msg.vy, msg.vx) + yaw0
            if (yaw_used or rate_used) and msg.vx < 0:
                speed = -speed  # x velocity decides the direction, whatever the frame
        if yaw_used:
            heading = msg.yaw + yaw0
        if yaw_used and rate_used:
            return
        if yaw_used or (vel_used and not rate_used):
            self._guided_heading(heading, speed)
        elif rate_used:
            self._guided_rate(msg.yaw_rate, speed)

    def _local_target(self, frame: int, x: float, y: float) -> tuple[float, float]:
        est = self.est
        if frame in _BODY_FRAMES:
            c, s = math.cos(est.psi), math.sin(est.psi)
            return (est.n + x * c - y * s, est.e + x * s + y * c)
        if frame == mav.MAV_FRAME_LOCAL_OFFSET_NED:
            return (est.n + x, est.e + y)
        return (x, y)  # LOCAL_NED: from the EKF origin

    def _guided_heading(self, heading: float, speed: float) -> None:
        g = self.guided
        self.nav.stop_wp()
        g.sub, g.heading, g.speed = "heading", wrap_pi(heading), speed
        g.target_time_us, g.have_target = self.t_us, True

    def _guided_rate(self, rate: float, speed: float) -> None:
        g = self.guided
        self.nav.stop_wp()
        g.sub, g.rate, g.speed = "rate", rate, speed
        g.target_time_us, g.have_target = self.t_us, True

    def _on_attitude_target(self, msg: Msg, link_id: int) -> None:
        """handle_set_attitude_target(): thrust x WP_SPEED, heading from q or body yaw rate."""
        if self.mode != GUIDED or msg.type_mask & mav.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
            return
        if not all(map(math.isfinite, [msg.thrust, msg.body_yaw_rate, *msg.q])):
            return
        speed = min(max(msg.thrust, -1.0), 1.0) * self.params["WP_SPEED"]
        if msg.type_mask & mav.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE:
            w, x, y, z = msg.q
            self._guided_heading(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)), speed)
        else:
            self._guided_rate(msg.body_yaw_rate, speed)

    def _on_mission_item(self, msg: Msg, link_id: int) -> None:
        """MISSION_ITEM(_INT) current=2 is a guided goto, 3 a change-alt; else the protocol."""
        if msg.current == 3:
            self._reply(link_id, mission_ack(msg, mav.MAV_MISSION_ACCEPTED))
            return
        if msg.current != 2:
            self._on_mission_protocol(msg, link_id)
            return
        ok = False
        if self.mode == GUIDED and msg.frame in GLOBAL_FRAMES:
            scale = 1 if msg.get_type() == "MISSION_ITEM_INT" else 1e7
            lat, lon = round(msg.x * scale), round(msg.y * scale)
            if valid_latlon(lat, lon):
                ok = self.set_destination(self._latlon_ne(lat, lon))
        result = mav.MAV_MISSION_ACCEPTED if ok else mav.MAV_MISSION_ERROR
        self._reply(link_id, mission_ack(msg, result))


def _finite_used(msg: Msg, mask: int, local: bool) -> bool:
    """Every field of a SET_POSITION_TARGET_* that its type_mask says is used is finite."""
    used: list[float] = []
    if not mask & _POS_IGNORE and local:
        used += [msg.x, msg.y]
    if not mask & _VEL_IGNORE:
        used += [msg.vx, msg.vy]
    if not mask & _YAW_IGNORE:
        used.append(msg.yaw)
    if not mask & _RATE_IGNORE:
        used.append(msg.yaw_rate)
    return all(map(math.isfinite, used))
