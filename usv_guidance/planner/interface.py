"""What every planner gives back from a step: :class:`PlannerStep`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .escape import EscapeEvent

__all__ = ["PlannerStep"]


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
