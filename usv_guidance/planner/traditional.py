"""The ``traditional`` planner: the plain APF of Eq. (1)-(7), which honestly stalls in traps."""

from __future__ import annotations

import numpy as np

from .base import ApfPlanner
from .escape import Escape, EscapeEvent
from .trap import enclosure_score

__all__ = ["TraditionalPlanner"]


class TraditionalPlanner(ApfPlanner):
    """Eq. (1)-(7): plain APF. A trap is detected and reported, and never escaped."""

    name = "traditional"
    improved = False

    def _on_trap(self, q: np.ndarray, u: float, f: np.ndarray, t: float) -> list[EscapeEvent]:
        rho0 = self.config.apf.rho0_m
        fresh = self._stall_at is None or float(np.hypot(*(q - self._stall_at))) > rho0
        self._stall_at = q
        if not fresh:
            return []
        s = enclosure_score(q, self.obstacles, rho0, reading=self.config.trap.enclosure_reading)
        self._enclosure = s
        esc = Escape(minimum=q, u_min=u, start_step=self._k, enclosure=s,
                     severe=s > self.config.trap.severe_enclosure, cause=self._cause)
        return [self._event("trap_detected", q, t, esc, None)]

    def _mode(self) -> str:
        if self._stall_at is not None and float(
            np.hypot(*(self._last_q - self._stall_at))
        ) <= self.config.apf.rho0_m:
            return "stalled"
        return "goal"

