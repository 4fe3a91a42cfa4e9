"""Mode changes and the navigating modes' shared parts (Rover/mode.cpp: Mode::enter(),
set_desired_location(), set_desired_speed(), get_desired_location(); mode_loiter.cpp and
mode_rtl.cpp). Mode numbers are in mode_numbers.py, GUIDED in guided.py, AUTO in auto.py.
A mixin of :class:`~usv_guidance.sim.autopilot.Autopilot`."""

from __future__ import annotations

import math

from . import telemetry
from .fence import destination_allowed
from .gcs import INFO, WARNING
from .guided import GuidedState
from .location import valid_latlon
from .mode_numbers import (
    AUTO,
    ENTERABLE,
    GUIDED,
    LOITER,
    NEEDS_POSITION,
    NEEDS_VELOCITY,
    RTL,
    SMART_RTL,
)
from .nav import Estimate, NavLimits

__all__ = ["ModeMixin"]


class ModeMixin:
    """Rover::set_mode() and what the modes share: loiter, waypoint driving, RTL."""

    def set_mode(self, number: int) -> bool:
        """Rover::set_mode(): same mode is a no-op success; refusal prints a warning."""
        if number == self.mode:
            return True
        if number not in ENTERABLE or not self._enter(number):
            self.send_text(WARNING, "Flight mode change failed")
            return False
        # Rover queues a heartbeat after a mode change
        self.broadcast(telemetry.heartbeat(self.snapshot()))
        return True

    def _enter(self, number: int) -> bool:
        """Mode::enter(): position checks only while armed, then the mode's own _enter()."""
        if self.armed and ((number in NEEDS_POSITION or number in NEEDS_VELOCITY)
                           and not self.position_ready):  # the mock's EKF never fails
            return False
        if number in (LOITER, RTL, SMART_RTL) and not self.position_ready:
            return False  # no stopping point / no home without a position
        previous = self.mode
        if previous == AUTO:
            self.auto.exit()
        self.mode = number
        self.init_speed(self.params["RTL_SPEED"] if number in (RTL, SMART_RTL) else 0.0)
        self.nav.stop_wp()
        if number == GUIDED:
            self.guided = GuidedState()
            if self.position_ready:
                self.start_loiter()  # a boat starts GUIDED loitering at its stopping point
            else:
                self.guided.sub = "stop"
        elif number == LOITER:
            self.start_loiter()
        elif number in (RTL, SMART_RTL):
            self._rtl_reached = False
            self.set_destination(self.home_ne())
        elif number == AUTO and not self.auto.enter():
            self.mode = previous
            return False
        return True

    def init_speed(self, speed: float = 0.0) -> None:
        """wp_nav.init(speed), as every navigating mode's _enter calls it: the speed it starts
        with (0: WP_SPEED), dropping any DO_CHANGE_SPEED."""
        self._speed_override = speed if speed > 0 else None

    def start_loiter(self) -> None:
        self.nav.stop_wp()
        self.loiter_point = self.nav.stopping_point(self.est, self._limits())
        if self.mode == GUIDED:
            self.guided.sub = "loiter"

    def _run_mode(self, lim: NavLimits) -> tuple[float, float]:
        """Run the current mode; returns the plant commands (u, r)."""
        m = self.mode
        est = self.est
        if m == GUIDED:
            self._run_guided(est, lim)
        elif m == LOITER:
            self.loiter(est, lim)
        elif m in (RTL, SMART_RTL):
            self._run_rtl(est, lim)
        elif m == AUTO:
            self.auto.update(est, lim)
        else:  # HOLD and the pilot modes without a pilot: motors stop, the boat drifts
            self.nav.idle()
        if not self.armed:
            self.nav.idle()
        return self.nav.u_des, self.nav.r_des

    def loiter(self, est: Estimate, lim: NavLimits) -> None:
        if self.loiter_point is None:
            self.loiter_point = (est.n, est.e)
        if self.armed:
            self.nav.update_loiter(self.loiter_point, est, lim)

    def navigate(self, est: Estimate, lim: NavLimits) -> bool:
        """AR_WPNav::update(); nothing happens (and nothing is reached) while disarmed."""
        if not self.armed:
            return False
        return self.nav.update_wp(est, lim)


    def _run_rtl(self, est: Estimate, lim: NavLimits) -> None:
        if self._rtl_reached:
            self.loiter(est, lim)
        elif self.navigate(est, lim):
            self._rtl_reached = True
            self.send_text(INFO, "Reached destination")
            self.start_loiter()


    def set_destination(self, dest: tuple[float, float], fast: bool = False) -> bool:
        """Mode::set_desired_location(): refused outside an enabled fence (or off the globe).
        ``fast``: pass the point without stopping (AUTO, another waypoint follows)."""
        lat, lon = self.ne_latlon(*dest)
        if not (math.isfinite(lat) and math.isfinite(lon)) or not valid_latlon(
                round(lat * 1e7), round(lon * 1e7)):
            return False
        if self.params["FENCE_ENABLE"] >= 1 and not destination_allowed(
                self.mission.fence, dest, self._latlon_ne):
            return False
        self.nav.set_destination(dest, self.est, self._limits(), fast=fast,
                                psc=self.mode == GUIDED)
        if self.mode == GUIDED:
            self.guided.sub = "wp"
            self.guided.notify = True
        return True

    def desired_location(self) -> tuple[float, float] | None:
        """get_desired_location(): what POSITION_TARGET_GLOBAL_INT echoes, if anything."""
        m = self.mode
        if m == GUIDED:
            if self.guided.sub == "wp":
                return self.nav.dest
            return self.loiter_point if self.guided.sub == "loiter" else None
        if m == LOITER or (m in (RTL, SMART_RTL) and self._rtl_reached):
            return self.loiter_point
        if m in (RTL, SMART_RTL) and self.nav.wp_active:
            return self.nav.dest
        if m == AUTO:
            return self.auto.desired_location()
        return None


    def set_desired_speed(self, speed: float, force: bool = False) -> bool:
        """Mode::set_desired_speed(): only while driving to a waypoint (AR_WPNav); ``force``
        for a mission's DO_CHANGE_SPEED, which runs between two legs."""
        navigating = (self.mode == GUIDED and self.guided.sub == "wp") or (
            self.mode in (RTL, SMART_RTL) and self.nav.wp_active) or (
            self.mode == AUTO and self.auto.sub in ("wp", "stop"))
        if not (navigating or force) or not math.isfinite(speed) or speed < 0.05:
            return False
        self._speed_override = speed
        return True
