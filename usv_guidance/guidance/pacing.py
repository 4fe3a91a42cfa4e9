"""When a steering loop steps the planner: :class:`StepPacer`, shared by the service's GUIDED
missions and AUTO-assist's take-overs (one rule, not two copies)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["StepPacer"]

# A boat slower than this fraction of its cruise speed still gets a planner step per the time
# one step takes at that speed, so a stall is seen by the trap test.
_STALL_FRACTION = 0.5


class StepPacer:
    """When the planner steps: each time the boat has covered ``step_m`` since the last step.

    The planner's trap test compares the displacement over its last few steps with the step
    length, so it must see positions sampled a step apart, as in its kinematic runs: sampled at
    every 0.1 s telemetry message it would take a boat circling in a minimum for one moving
    straight. A step is also due when the time for one step at half the commanded speed has
    passed (a stalled boat is trapped, not ignored), and when the caller says so (the boat
    within the goal tolerance).
    """

    def __init__(self, step_m: float) -> None:
        self.step_m = step_m
        self._travelled = 0.0
        self._last_pos: np.ndarray | None = None
        self._last_tick = -math.inf

    def due(self, pos: np.ndarray, now: float, speed_cmd: float, at_once: bool = False
            ) -> bool:
        """Count the way from the last position to ``pos``; whether to step now (then the
        count restarts)."""
        if self._last_pos is not None:
            self._travelled += float(np.hypot(*(pos - self._last_pos)))
        self._last_pos = pos
        max_interval = self.step_m / (_STALL_FRACTION * speed_cmd)
        if not (self._travelled >= self.step_m or now - self._last_tick >= max_interval
                or at_once):
            return False
        self._travelled, self._last_tick = 0.0, now
        return True

    def now(self) -> None:
        """The next position is due, whatever the way covered (a new goal: plan it at once)."""
        self._last_tick = -math.inf
