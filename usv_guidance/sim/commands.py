"""COMMAND_LONG / COMMAND_INT and SET_MODE (Rover/GCS_MavLink_Rover.cpp and GCS_Common.cpp's
handle_command_*): one handler per MAV_CMD, answered by COMMAND_ACK, with any data the command
asks for queued right after the ACK. A mixin of
:class:`~usv_guidance.sim.autopilot.Autopilot`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from ..scenario import GeoOrigin
from . import telemetry
from .arming import FORCE_ARM, FORCE_ARM_DISARM
from .auto import RUNNING
from .dynamics import DT_US
from .gcs import ACCEPTED, DENIED, FAILED, UNSUPPORTED, Msg
from .guided import GuidedMixin
from .location import valid_latlon
from .mission import MissionItem
from .mode_numbers import AUTO, RTL
from .streams import STREAMABLE

__all__ = ["CommandsMixin"]

# common.xml's MAV_CMD_DO_SET_GLOBAL_ORIGIN, newer than the pymavlink dialect
MAV_CMD_DO_SET_GLOBAL_ORIGIN = 611
# Commands that carry a location: as COMMAND_LONG they have no frame -> UNSUPPORTED
_LOCATION_COMMANDS = {mav.MAV_CMD_DO_REPOSITION}
_SPEED_TYPES = {mav.SPEED_TYPE_AIRSPEED, mav.SPEED_TYPE_GROUNDSPEED}


class CommandsMixin:
    """The MAV_CMD handlers; each returns a MAV_RESULT."""

    def _on_command(self, msg: Msg, link_id: int) -> None:
        is_int = msg.get_type() == "COMMAND_INT"
        cmd = msg.command
        if not is_int and cmd in _LOCATION_COMMANDS:
            result = UNSUPPORTED  # no frame in COMMAND_LONG (try_command_long_as_command_int)
        else:
            handler = _COMMANDS.get(cmd)
            try:
                result = handler(self, msg, link_id, is_int) if handler else UNSUPPORTED
            except (ValueError, OverflowError):  # NaN/inf where an integer was needed
                self._after_ack.clear()
                result = DENIED
        self._reply(link_id, mav.MAVLink_command_ack_message(
            cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        for follow in self._after_ack:
            self._reply(link_id, follow)
        self._after_ack.clear()
        if self._reboot_after_ack:  # the ACK goes out first, then the autopilot goes quiet
            self._reboot_after_ack = False
            self._reboots_at.insert(0, self.t_us + DT_US)  # after this tick's output

    def _on_set_mode(self, msg: Msg, link_id: int) -> None:
        result = self._set_mode_common(msg.base_mode, msg.custom_mode)
        self._reply(link_id, mav.MAVLink_command_ack_message(
            mav.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, msg.get_srcSystem(),
            msg.get_srcComponent()))

    def _set_mode_common(self, base_mode: float, custom_mode: float) -> int:
        if not int(base_mode) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return DENIED
        return ACCEPTED if self.set_mode(int(custom_mode)) else FAILED

    def _cmd_do_set_mode(self, msg: Msg, link_id: int, is_int: bool) -> int:
        return self._set_mode_common(msg.param1, msg.param2)

    def _cmd_arm(self, msg: Msg, link_id: int, is_int: bool) -> int:
        p1, p2 = msg.param1, round(msg.param2)
        if p1 == 1:
            return ACCEPTED if self.arm(force=p2 in (FORCE_ARM, FORCE_ARM_DISARM)) else FAILED
        if p1 == 0:
            return ACCEPTED if self.disarm(force=p2 == FORCE_ARM_DISARM) else FAILED
        return UNSUPPORTED


    def _cmd_change_speed(self, msg: Msg, link_id: int, is_int: bool) -> int:
        if int(msg.param1) not in _SPEED_TYPES:  # climb/descent speeds are denied
            return DENIED
        return ACCEPTED if self.set_desired_speed(msg.param2) else FAILED


    def _cmd_rtl(self, msg: Msg, link_id: int, is_int: bool) -> int:
        return ACCEPTED if self.set_mode(RTL) else FAILED

    def _cmd_mission_start(self, msg: Msg, link_id: int, is_int: bool) -> int:
        if msg.param1 != 0 or msg.param2 != 0:
            return DENIED
        return ACCEPTED if self.set_mode(AUTO) else FAILED

    def _cmd_set_home(self, msg: Msg, link_id: int, is_int: bool) -> int:
        lat, lon = (msg.x / 1e7, msg.y / 1e7) if is_int else (msg.param5, msg.param6)
        return ACCEPTED if self._set_home(msg.param1 == 1, lat, lon) else DENIED

    def set_home_from_item(self, item: MissionItem) -> None:
        """A mission's DO_SET_HOME (p1 = 1: here)."""
        self._set_home(item.params[0] == 1, item.x / 1e7, item.y / 1e7)

    def _set_home(self, here: bool, lat: float, lon: float) -> bool:
        """DO_SET_HOME: p1 = 1 or 0/0 = the current position; home moves, the EKF origin not."""
        if here or (lat == 0 and lon == 0):
            lat, lon = self.ne_latlon(self.est.n, self.est.e)
        elif not valid_latlon(round(lat * 1e7), round(lon * 1e7)):
            return False
        self.home = GeoOrigin(lat, lon, self.origin.alt)
        self.broadcast(telemetry.home_position(self.snapshot()))
        return True

    def _cmd_set_mission_current(self, msg: Msg, link_id: int, is_int: bool) -> int:
        """DO_SET_MISSION_CURRENT: FAILED where AP_Mission::set_current_cmd() fails; the new
        current item follows the ACK in MISSION_CURRENT."""
        if not self._set_mission_current(int(msg.param1)):
            return FAILED
        self._after_ack.append(telemetry.mission_current(self.snapshot()))
        return ACCEPTED

    def _set_mission_current(self, seq: int) -> bool:
        """Set the current mission item (see AutoMode.set_current): started at once while
        the mission runs in AUTO, else where AUTO will resume."""
        if seq < 0:
            return False
        if self.mode == AUTO and self.auto.state == RUNNING:
            self.nav.stop_wp()  # restart the leg from the stopping point
        return self.auto.set_current(seq)

    def _cmd_request_message(self, msg: Msg, link_id: int, is_int: bool) -> int:
        """REQUEST_MESSAGE: FAILED for ids ArduPilot has no mapping for; data queued after
        the ACK, or nothing when unavailable."""
        msg_id = int(msg.param1)
        if msg_id == mav.MAVLINK_MSG_ID_MESSAGE_INTERVAL:  # for param2's id
            target = int(msg.param2)
            if not 0 <= target <= 0xFFFF:
                return FAILED
            self._after_ack.append(mav.MAVLink_message_interval_message(
                target, self._links[link_id].streams.interval_us(target) or -1))
            return ACCEPTED
        if msg_id not in STREAMABLE:
            return FAILED
        out = self._make(msg_id, self.snapshot())
        if out is not None:
            self._after_ack.append(out)
        return ACCEPTED

    def _cmd_set_global_origin(self, msg: Msg, link_id: int, is_int: bool) -> int:
        """DENIED for a bad location, else FAILED: the EKF origin is set once, at boot."""
        lat, lon = (msg.x, msg.y) if is_int else (round(msg.param5 * 1e7), round(msg.param6 * 1e7))
        return FAILED if valid_latlon(lat, lon) and (lat or lon) else DENIED

    def _cmd_reboot(self, msg: Msg, link_id: int, is_int: bool) -> int:
        """handle_preflight_reboot(): refused armed; p1 1 (reboot) or 3 (bootloader)."""
        if self.armed:
            return FAILED
        if msg.param1 not in (1, 3):
            return UNSUPPORTED
        self._reboot_after_ack = True
        return ACCEPTED

    def _cmd_get_home(self, msg: Msg, link_id: int, is_int: bool) -> int:
        self._after_ack.append(telemetry.home_position(self.snapshot()))
        return ACCEPTED

    def _cmd_capabilities(self, msg: Msg, link_id: int, is_int: bool) -> int:
        if int(msg.param1) != 1:
            return UNSUPPORTED
        self._after_ack.append(telemetry.autopilot_version(self.snapshot()))
        return ACCEPTED

    def _cmd_set_interval(self, msg: Msg, link_id: int, is_int: bool) -> int:
        msg_id, interval = int(msg.param1), int(msg.param2)
        if msg.param3 != 0 or interval < -1:
            return DENIED
        if msg_id not in STREAMABLE:
            return DENIED
        self._links[link_id].streams.set_interval(msg_id, interval)
        return ACCEPTED

    def _cmd_get_interval(self, msg: Msg, link_id: int, is_int: bool) -> int:
        msg_id = int(msg.param1)
        if not 0 <= msg_id <= 0xFFFF:
            return FAILED  # cannot even be answered in MESSAGE_INTERVAL's uint16
        if msg_id not in STREAMABLE:
            self._after_ack.append(mav.MAVLink_message_interval_message(msg_id, 0))
            return FAILED
        iv = self._links[link_id].streams.interval_us(msg_id)
        self._after_ack.append(mav.MAVLink_message_interval_message(msg_id, iv or -1))
        return ACCEPTED


_COMMANDS: dict[int, Callable[[Any, mav.MAVLink_message, int, bool], int]] = {
    mav.MAV_CMD_DO_SET_MODE: CommandsMixin._cmd_do_set_mode,
    mav.MAV_CMD_COMPONENT_ARM_DISARM: CommandsMixin._cmd_arm,
    mav.MAV_CMD_DO_REPOSITION: GuidedMixin._cmd_reposition,
    mav.MAV_CMD_DO_CHANGE_SPEED: CommandsMixin._cmd_change_speed,
    mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: CommandsMixin._cmd_rtl,
    mav.MAV_CMD_MISSION_START: CommandsMixin._cmd_mission_start,
    mav.MAV_CMD_DO_SET_HOME: CommandsMixin._cmd_set_home,
    mav.MAV_CMD_DO_SET_MISSION_CURRENT: CommandsMixin._cmd_set_mission_current,
    mav.MAV_CMD_REQUEST_MESSAGE: CommandsMixin._cmd_request_message,
    mav.MAV_CMD_GET_HOME_POSITION: CommandsMixin._cmd_get_home,
    MAV_CMD_DO_SET_GLOBAL_ORIGIN: CommandsMixin._cmd_set_global_origin,
    mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: CommandsMixin._cmd_reboot,
    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: CommandsMixin._cmd_capabilities,
    mav.MAV_CMD_SET_MESSAGE_INTERVAL: CommandsMixin._cmd_set_interval,
    mav.MAV_CMD_GET_MESSAGE_INTERVAL: CommandsMixin._cmd_get_interval,
}

