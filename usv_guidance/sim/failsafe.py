"""The GCS failsafe (Rover/failsafe.cpp): a GCS heartbeat lost for FS_GCS_TIMEOUT, then
FS_TIMEOUT more, triggers FS_ACTION. A mixin of :class:`~usv_guidance.sim.autopilot.Autopilot`."""

from __future__ import annotations

from .gcs import INFO, WARNING, Msg
from .mode_numbers import AUTO, HOLD, RTL, SMART_RTL

__all__ = ["FailsafeMixin", "GCS_CHECK_TICKS"]

GCS_CHECK_TICKS = 5  # gcs_failsafe_check runs at 10 Hz


class FailsafeMixin:
    """gcs_failsafe_check(), failsafe_trigger() and what counts as hearing from the GCS."""

    def _gcs_failsafe_check(self) -> None:
        """Rover::gcs_failsafe_check() + failsafe_trigger() (Rover/failsafe.cpp)."""
        if self.params["FS_GCS_ENABLE"] < 1 or self._gcs_seen_us is None:
            return
        timeout_us = self.params["FS_GCS_TIMEOUT"] * 1e6
        on = self.t_us - self._gcs_seen_us >= timeout_us
        old_bits = self._fs_bits
        self._fs_bits = 1 if on else 0
        if old_bits == 0 and self._fs_bits:
            self._fs_start_us = self.t_us
        if self._fs_triggered and not self._fs_bits:
            self.send_text(INFO, "GCS Failsafe Cleared")
        self._fs_triggered &= self._fs_bits
        hold_ok = self.mode != HOLD or (int(self.params["FS_OPTIONS"]) & 1)
        if (not self._fs_triggered and self._fs_bits
                and self.t_us - self._fs_start_us > self.params["FS_TIMEOUT"] * 1e6
                and self.mode != RTL and hold_ok):
            self._fs_triggered = self._fs_bits
            self.send_text(WARNING, "GCS Failsafe")
            if self.mode == AUTO and self.params["FS_GCS_ENABLE"] == 2:
                self.send_text(WARNING, "Failsafe - Continuing Auto Mode")
            else:
                self._failsafe_action(int(self.params["FS_ACTION"]))

    def _failsafe_action(self, action: int) -> None:
        if action == 0:
            return
        if action in (3, 4) and self.set_mode(SMART_RTL):
            return
        if action in (1, 3) and self.set_mode(RTL):
            return
        self.set_mode(HOLD)

    @property
    def gcs_last_seen_us(self) -> int | None:
        """Sim time of the last HEARTBEAT/MANUAL_CONTROL/RC override from SYSID_MYGCS."""
        return self._gcs_seen_us

    @property
    def failsafe_active(self) -> bool:
        return bool(self._fs_triggered)


    def _on_heartbeat(self, msg: Msg, link_id: int) -> None:
        self._note_gcs(msg)

    def _note_gcs(self, msg: Msg) -> None:
        """GCS_MAVLINK::handle_heartbeat(): only the GCS sysid counts, whatever its MAV_TYPE."""
        if msg.get_srcSystem() == int(self.params["SYSID_MYGCS"]):
            self._gcs_seen_us = self.t_us


    def _on_manual_control(self, msg: Msg, link_id: int) -> None:
        self._note_gcs(msg)
