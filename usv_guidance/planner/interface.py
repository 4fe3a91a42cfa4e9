"""What every planner is to its driver: :class:`Planner`, stepped into :class:`PlannerStep`\\ s.

The kinematic run, the service's missions and AUTO-assist drive a planner through
:class:`Planner` alone, so any of them can step the improved, traditional or SA planner, or a
wrapper around one (the traffic planners of :mod:`usv_guidance.planner.traffic.avoidance`, the
service's AIS :class:`~usv_guidance.guidance.ais_avoidance.AvoidingPlanner`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .escape import EscapeEvent

__all__ = ["Planner", "PlannerStep"]


@dataclass(frozen=True)
class PlannerStep:
    """The result of one planner step.

    direction (2,) unit vector of the commanded motion (zeros at the goal or when stalled with
    no free direction); next_point (2,) = position + step * direction, never inside an
    obstacle; force (2,) the resultant used; mode "goal" | "escape" | "reached" | "stalled";
    virtual_target (2,) or None; enclosure the Eq. (14) score of the last trap; reached within
    goal tolerance of the current goal; events the escape events of this step.
    """

    direction: np.ndarray
    next_point: np.ndarray
    force: np.ndarray
    mode: str
    virtual_target: np.ndarray | None
    enclosure: float
    reached: bool
    events: tuple[EscapeEvent, ...]


@runtime_checkable
class Planner(Protocol):
    """A planner as its driver sees it: a name, the current goal to set, and a step.

    Not thread-safe; one instance per vessel.
    """

    name: str

    def set_goal(self, goal: Any) -> None:
        """Start the next leg toward ``goal`` (2,) [n, e] m."""
        ...

    def step(self, position: Any, *, heading: float | None = None, speed: float | None = None,
             t: float | None = None, step_m: float | None = None) -> PlannerStep:
        """One planner step from ``position`` (2,) [n, e] m.

        ``heading`` (degrees, bearing from north toward east), when given, is the vessel's
        actual heading (without it, the last commanded direction, which is the heading in the
        offline kinematic run); ``speed`` (m/s) own speed where the planner uses it; ``t`` (s)
        stamps events (the call index when None); ``step_m`` is the travel per call (the
        config's ``step_m`` when None).
        """
        ...
