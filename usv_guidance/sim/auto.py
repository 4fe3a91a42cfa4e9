"""Rover's AUTO mode as the mock runs it (Rover/mode_auto.cpp over AP_Mission), on the stored
mission.

Navigation commands: NAV_WAYPOINT (param1 = seconds to loiter on arrival), NAV_LOITER_UNLIM,
NAV_LOITER_TIME (param1 seconds) and NAV_RETURN_TO_LAUNCH. DO_CHANGE_SPEED sets the speed
("speed: X m/s") until AUTO is entered again or an RTL item starts (wp_nav.init() in their
_enter resets it to WP_SPEED, RTL_SPEED for RTL); one run while the boat loiters (entering AUTO
on it, or after a loiter item) does nothing, as on Rover 4.7;
DO_SET_HOME moves home; other known DO_* commands are accepted without effect and unknown ones
are skipped with "Skipping invalid cmd #N", as ModeAuto::verify_command does. Every command
started says "Mission: N TYPE" (AP_Mission::start_command).

A waypoint followed by another navigation command that has a location of its own, with no
loiter time, is a "fast" waypoint: the boat passes it without stopping, as AR_WPNav's S-curves
do. Otherwise (the last one, or one before an RTL, whose location is empty) the boat stops on
it, and a boat loiters.

AP_Mission's state machine, which MISSION_CURRENT reports: STOPPED (never started, or AUTO was
left), RUNNING (in AUTO), COMPLETE (after the last command). Entering AUTO resumes the current
navigation command (MIS_RESTART 0) or starts from item 1 (MIS_RESTART 1, or after COMPLETE).
MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT (:meth:`AutoMode.set_current`) start the item at
once while RUNNING; otherwise they only move the current item and leave the mission STOPPED,
to be resumed there by the next entry into AUTO (also after COMPLETE: setting an item then does
not restart the boat, even in AUTO).

After a navigation command completes, the DO commands behind it run one per update, the first
in the same update (AP_Mission::advance_current_nav_cmd / advance_current_do_cmd). Each
completed command is announced by MISSION_ITEM_REACHED, through ArduPilot's one queued slot per
update: when a waypoint is followed by a DO command, only the DO command's number goes out.

Messages: "Reached waypoint #N" (or "... Loiter for S seconds") on arrival, "Mission Complete"
(NOTICE) after the last command, then MIS_DONE_BEHAVE: 0 stop in AUTO (no position target),
1 loiter in AUTO, 2 ACRO, 3 MANUAL.
"""

from __future__ import annotations

from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mav

from .mission import MISSION, MissionItem, MissionStore
from .mode_numbers import ACRO, MANUAL
from .nav import Estimate, Navigator, NavLimits
from .params import ParamTable

__all__ = ["AutoMode", "Vehicle", "STOPPED", "RUNNING", "COMPLETE"]

NAV_WAYPOINT, NAV_LOITER_UNLIM = mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_UNLIM
NAV_LOITER_TIME, NAV_RTL = mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH
DO_CHANGE_SPEED, DO_SET_HOME = mav.MAV_CMD_DO_CHANGE_SPEED, mav.MAV_CMD_DO_SET_HOME
_NAV = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RTL}
_NAV_LAST = mav.MAV_CMD_NAV_LAST  # AP_Mission::is_nav_cmd: ids up to here, and SET_YAW_SPEED
# DO commands ModeAuto accepts whose effect the mock does not model (ROI, reverse, fence, ...)
_QUIET_DO = {mav.MAV_CMD_DO_SET_REVERSE, mav.MAV_CMD_DO_SET_ROI_LOCATION,
             mav.MAV_CMD_DO_SET_ROI_NONE, mav.MAV_CMD_DO_SET_ROI, mav.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
             mav.MAV_CMD_DO_FENCE_ENABLE, mav.MAV_CMD_DO_GUIDED_LIMITS}
_KNOWN_DO = _QUIET_DO | {DO_CHANGE_SPEED, DO_SET_HOME}
# AP_Mission::Mission_Command::type(), for "Mission: N TYPE"
_TYPE_NAMES = {
    NAV_WAYPOINT: "WP", NAV_RTL: "RTL", NAV_LOITER_UNLIM: "LoitUnlim", NAV_LOITER_TIME: "LoitTime",
    DO_CHANGE_SPEED: "ChangeSpeed", DO_SET_HOME: "SetHome",
    mav.MAV_CMD_DO_SET_REVERSE: "SetReverse",
    mav.MAV_CMD_DO_SET_ROI: "SetROI", mav.MAV_CMD_DO_SET_CAM_TRIGG_DIST: "SetCamTrigDst",
    mav.MAV_CMD_DO_FENCE_ENABLE: "FenceEnable", mav.MAV_CMD_DO_GUIDED_LIMITS: "GuidedLimits",
    mav.MAV_CMD_NAV_LOITER_TURNS: "LoitTurns", mav.MAV_CMD_NAV_DELAY: "Delay",
    mav.MAV_CMD_CONDITION_DELAY: "CondDelay", mav.MAV_CMD_CONDITION_DISTANCE: "CondDist"}
_INFO, _NOTICE, _WARNING = mav.MAV_SEVERITY_INFO, mav.MAV_SEVERITY_NOTICE, mav.MAV_SEVERITY_WARNING
_CRITICAL = mav.MAV_SEVERITY_CRITICAL
_AT_REST_M_S = 0.3
STOPPED, RUNNING, COMPLETE = "stopped", "running", "complete"  # AP_Mission::mission_state
_MISSION_STATES = {STOPPED: mav.MISSION_STATE_NOT_STARTED, RUNNING: mav.MISSION_STATE_ACTIVE,
                   COMPLETE: mav.MISSION_STATE_COMPLETE}


class Vehicle(Protocol):
    """What AUTO needs of the vehicle it drives (Rover's Mode base class services)."""

    t_us: int
    mode: int
    est: Estimate
    params: ParamTable
    loiter_point: tuple[float, float] | None

    def send_text(self, severity: int, text: str) -> None: ...
    def broadcast(self, msg: mav.MAVLink_message) -> None: ...
    def set_mode(self, number: int) -> bool: ...
    def start_loiter(self) -> None: ...
    def loiter(self, est: Estimate, lim: NavLimits) -> None: ...
    def navigate(self, est: Estimate, lim: NavLimits) -> bool: ...
    def set_destination(self, dest: tuple[float, float], fast: bool = False) -> bool: ...
    def set_desired_speed(self, speed: float, force: bool = False) -> bool: ...
    def init_speed(self, speed: float = 0.0) -> None: ...
    def home_ne(self) -> tuple[float, float]: ...
    def item_ne(self, it: MissionItem) -> tuple[float, float]: ...
    def set_home_from_item(self, item: MissionItem) -> None: ...


def is_nav(item: MissionItem) -> bool:
    """AP_Mission::is_nav_cmd()."""
    return item.command <= _NAV_LAST or item.command == mav.MAV_CMD_NAV_SET_YAW_SPEED


class AutoMode:
    """Mission progress (AP_Mission) and the AUTO sub-mode: ``wp``, ``loiter`` or ``stop``.

    ``mission`` is the stored mission, ``nav`` the controllers AUTO steers with, ``ap`` the
    vehicle's services (see :class:`Vehicle`)."""

    def __init__(self, mission: MissionStore, nav: Navigator, ap: Vehicle) -> None:
        self.mission = mission
        self.nav = nav
        self.ap = ap
        self.seq = 0  # current navigation command (MISSION_CURRENT.seq); 0: none loaded
        self.state = STOPPED
        self.sub = "stop"
        self._resume_from = 0  # set_current() on a DO item: resume runs it again
        self._do_verify: MissionItem | None = None  # started, verified at the next update
        self._do_next: int | None = None  # where to look for the next DO command
        self._reached: int | None = None  # this update's MISSION_ITEM_REACHED (one slot)
        self._hold_until_us: int | None = None
        self._announced = False  # "Reached waypoint" sent for the current command
        self._leg_origin = (0.0, 0.0)  # where the current leg started (its finish line)

    @property
    def complete(self) -> bool:
        return self.state == COMPLETE

    def mission_state(self) -> int:
        """MISSION_CURRENT.mission_state (GCS_MAVLINK::mission_state())."""
        if self.mission.count(MISSION) <= 1:
            return mav.MISSION_STATE_NO_MISSION
        return _MISSION_STATES[self.state]

    def reset(self) -> None:
        """AP_Mission::reset(): no command loaded, the next start is from item 1 (on disarm
        outside AUTO, a new mission, a reboot). A running mission stops."""
        self.seq = self._resume_from = 0
        self._do_verify = self._do_next = None
        if self.state == RUNNING:
            self.state = STOPPED

    def mission_changed(self) -> None:
        """A new mission was stored. ModeAuto::update() restarts a running waypoint command
        (mis_change_detector); otherwise the mission starts afresh."""
        if self.state == RUNNING and self.sub == "wp" and 0 < self.seq < self.mission.count(
                MISSION):
            if self._advance(self.seq):
                self.ap.send_text(_CRITICAL, "Auto mission changed, restarted command")
            self._flush_reached()
            return
        self.reset()

    def enter(self) -> bool:
        """ModeAuto::_enter() + AP_Mission::start_or_resume()."""
        if self.mission.count(MISSION) <= 1:
            self.ap.send_text(_NOTICE, "No Mission. Can't set AUTO.")
            return False
        restart = self.ap.params["MIS_RESTART"] >= 1
        if restart or self.state == COMPLETE or self.seq == 0:
            self.reset()
            start = 1
        else:
            start = self._resume_from or self.seq
        # a boat enters AUTO loitering (Rover starts the mission on its next update; here at
        # once), which is what a DO command run on the way sees
        self._loiter(None)
        self.state = RUNNING
        self._advance(start)
        self._flush_reached()
        return True

    def exit(self) -> None:
        """ModeAuto::_exit(): a running mission stops (and is resumed on the next entry)."""
        if self.state == RUNNING:
            self.state = STOPPED

    def set_current(self, seq: int) -> bool:
        """AP_Mission::set_current_cmd() (MISSION_SET_CURRENT, DO_SET_MISSION_CURRENT); False
        for an item that does not exist or, outside a running mission, when no navigation
        command follows it."""
        items = self.mission.items(MISSION)
        if seq >= len(items) or len(items) <= 1:
            return False
        seq = max(seq, 1)
        if self.state == RUNNING:
            ok = self._advance(seq)
            self._flush_reached()
            return ok
        nav = next((it.seq for it in items[seq:] if is_nav(it)), None)
        if nav is None:
            self.seq = 0
            return False
        self.seq, self._resume_from, self.state = nav, seq, STOPPED
        self._do_verify = self._do_next = None
        return True

    def desired_location(self) -> tuple[float, float] | None:
        if self.sub == "wp" and self.nav.wp_active:
            return self.nav.dest
        return self.ap.loiter_point if self.sub == "loiter" else None

    # ------------------------------------------------------------------ per tick
    def update(self, est: Estimate, lim: NavLimits) -> None:
        """ModeAuto::update(): the mission (AP_Mission::update) then the sub-mode."""
        items = self.mission.items(MISSION)
        if self.state == RUNNING:
            if self.seq >= len(items):
                self._finish()  # the mission was cleared or shortened under us
            elif self.seq == 0:
                self._advance(1)
        self._run_sub(items, est, lim)
        if self.state == RUNNING:
            self._update_do(items)
        self._flush_reached()

    def _run_sub(self, items: list[MissionItem], est: Estimate, lim: NavLimits) -> None:
        ap = self.ap
        if self.sub == "stop":
            self.nav.update_stop(est, lim)
        elif self.sub == "loiter":
            ap.loiter(est, lim)
            if (self._hold_until_us is not None and ap.t_us >= self._hold_until_us
                    and self.state == RUNNING):
                self._completed(items[self.seq])
        elif ap.navigate(est, lim) and self.state == RUNNING and (
                self.nav.fast or est.speed < _AT_REST_M_S or self._past(est)):
            # a stop is reached with the boat at rest on it (or past it): AR_WPNav's S-curve
            # ends there with the boat, where the mock's shaped target leads it by metres
            self._arrived(items[self.seq])

    def _past(self, est: Estimate) -> bool:
        """Beyond the line through the destination square to the leg."""
        if self.nav.dest is None:
            return False
        (dn, de), (on, oe) = self.nav.dest, self._leg_origin
        return (est.n - dn) * (dn - on) + (est.e - de) * (de - oe) > 0

    def _update_do(self, items: list[MissionItem]) -> None:
        """The DO command in progress completes (they all complete at once); the next one
        before the following navigation command starts on the update after."""
        if self._do_verify is not None:
            item, self._do_verify = self._do_verify, None
            if item.command not in _KNOWN_DO:
                self.ap.send_text(_WARNING, f"Skipping invalid cmd #{item.command}")
            self._reached = item.seq
            self._do_next = item.seq + 1
        elif self._do_next is not None:
            i, self._do_next = self._do_next, None
            if i < len(items) and not is_nav(items[i]):
                self._start_do(items[i])

    def _flush_reached(self) -> None:
        if self._reached is not None:
            self.ap.broadcast(mav.MAVLink_mission_item_reached_message(self._reached))
            self._reached = None

    def _arrived(self, item: MissionItem) -> None:
        ap = self.ap
        if item.command == NAV_RTL:
            self._completed(item)
            return
        hold_s = max(item.params[0], 0.0) if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0
        if not self._announced:
            self._announced = True
            text = f"Reached waypoint #{item.seq}"
            if hold_s > 0:
                text += f". Loiter for {int(hold_s)} seconds"
            ap.send_text(_INFO, text)
        if item.command == NAV_LOITER_UNLIM:
            self._loiter(None)
        elif hold_s > 0:
            self._loiter(ap.t_us + int(hold_s * 1e6))
        else:
            self._completed(item)

    def _loiter(self, until_us: int | None) -> None:
        self.ap.start_loiter()
        self.sub = "loiter"
        self._hold_until_us = until_us

    def _completed(self, item: MissionItem) -> None:
        if item.command == NAV_LOITER_TIME:
            self.ap.send_text(_WARNING, "Finished active loiter")
        self._reached = item.seq
        self._advance(item.seq + 1)

    def _advance(self, seq: int) -> bool:
        """AP_Mission::advance_current_nav_cmd(seq): start the first DO command on the way and
        the next navigation command; past the end, the mission is complete (False)."""
        items = self.mission.items(MISSION)
        self._hold_until_us = None
        self._announced = False
        self._do_verify = self._do_next = None
        started_do = False
        for item in items[seq:]:
            if is_nav(item):
                self.seq, self._resume_from = item.seq, 0
                self._start_nav(item, items)
                return True
            if not started_do:
                started_do = True
                self._start_do(item)
        self._finish()
        return False

    def _start_nav(self, item: MissionItem, items: list[MissionItem]) -> None:
        ap = self.ap
        self._say_start(item)
        self._leg_origin = (ap.est.n, ap.est.e)
        self.sub = "wp"
        if item.command == NAV_RTL:
            ap.init_speed(ap.params["RTL_SPEED"])  # ModeRTL::_enter(), as start_RTL() runs it
            ap.set_destination(ap.home_ne())
            return
        if item.command not in _NAV:
            self.sub = "stop"  # a navigation command the mock cannot fly: stays on it
            return
        ap.set_destination(ap.item_ne(item), fast=self._fast(item, items))

    def _fast(self, item: MissionItem, items: list[MissionItem]) -> bool:
        """ModeAuto::do_nav_wp(): pass through when the next navigation command has a location
        of its own (an empty one, as RTL's, is sanitised to this waypoint: a stop)."""
        if item.command != NAV_WAYPOINT or item.params[0] > 0:
            return False
        nxt = next((it for it in items[item.seq + 1:] if is_nav(it)), None)
        return nxt is not None and (nxt.x, nxt.y) != (0, 0) and (nxt.x, nxt.y) != (item.x, item.y)

    def _start_do(self, item: MissionItem) -> None:
        ap = self.ap
        self._say_start(item)
        self._do_verify = item
        if item.command == DO_CHANGE_SPEED:
            # in a loiter (AUTO's entry, a loiter item) ModeAuto hands the speed to mode_loiter,
            # which refuses it: no text, and the waypoint after it keeps its speed
            if item.params[1] > 0 and self.sub != "loiter" and ap.set_desired_speed(
                    item.params[1], force=True):
                ap.send_text(_INFO, f"speed: {item.params[1]:.1f} m/s")
        elif item.command == DO_SET_HOME:
            ap.set_home_from_item(item)

    def _say_start(self, item: MissionItem) -> None:
        self.ap.send_text(_INFO, f"Mission: {item.seq} {_TYPE_NAMES.get(item.command, '?')}")

    def _finish(self) -> None:
        """AP_Mission::complete() + ModeAuto::exit_mission(); the current item stays the
        last navigation command."""
        ap = self.ap
        self.state = COMPLETE
        self._do_verify = self._do_next = None
        ap.send_text(_NOTICE, "Mission Complete")
        behave = int(ap.params["MIS_DONE_BEHAVE"])
        if behave == 1:
            self._loiter(None)
            return
        if behave in (2, 3) and ap.set_mode(ACRO if behave == 2 else MANUAL):
            return
        self.nav.stop_wp()
        self.sub = "stop"
