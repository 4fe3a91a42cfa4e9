"""Arming and disarming (AP_Arming_Rover): the pre-arm checks the mock can fail and the
"Throttle armed/disarmed" messages. A mixin of :class:`~usv_guidance.sim.autopilot.Autopilot`."""

from __future__ import annotations

from .gcs import CRITICAL, INFO
from .mode_numbers import AUTO, NEEDS_POSITION, NEEDS_VELOCITY, NOT_ARMABLE

__all__ = ["ArmingMixin", "FORCE_ARM", "FORCE_ARM_DISARM"]

# COMPONENT_ARM_DISARM param2 magic numbers (AP_Arming)
FORCE_ARM, FORCE_ARM_DISARM = 2989, 21196


class ArmingMixin:
    """arm() / disarm() / the pre-arm check."""

    def arm(self, force: bool = False) -> bool:
        """AP_Arming_Rover::arm(): pre-arm checks unless forced, then "Throttle armed"."""
        if self.armed:
            return True
        if not force and self.params["ARMING_CHECK"] != 0:
            problem = self.arming_problem()
            if problem:
                self.send_text(CRITICAL, f"Arm: {problem}")
                return False
        self.armed = True
        self.send_text(INFO, "Throttle armed")
        return True

    def disarm(self, force: bool = False) -> bool:
        if not self.armed:
            return True
        self.armed = False
        if self.mode != AUTO:
            self.auto.reset()  # mission.reset() on disarm outside AUTO
        self.send_text(INFO, "Throttle disarmed")
        return True

    def arming_problem(self) -> str:
        if self.mode in NOT_ARMABLE:
            return "Mode not armable"
        needs_ekf = self.mode in NEEDS_POSITION or self.mode in NEEDS_VELOCITY
        if needs_ekf and not self.position_ready:
            return "Need Position Estimate"
        if self.params["WP_SPEED"] <= 0:
            return "WP_SPEED too low"
        return ""
