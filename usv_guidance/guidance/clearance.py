"""What the service itself sees of its clearance: the boat's reported position against the map.

The truth (the simulator's track, SIMSTATE) is not there on a boat, but the autopilot's own
position is, and "reached" must not hide a hull contact or a pass under the margin. A
:class:`ClearanceWatch` is fed every position of a flight; it says when the boat comes within
``margin_m`` of an obstacle's boundary (a pass under the margin) and within ``hull_radius_m``
(a contact: the hull touches, or is inside), once per entry rather than every fix, and keeps
the closest approach for the report. Pure: the flight records, says and ends the mission.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..planner.obstacles import Obstacles

__all__ = ["ClearanceWatch", "Change"]

Zone = Literal["clear", "under_margin", "contact"]
_RANK: dict[str, int] = {"clear": 0, "under_margin": 1, "contact": 2}  # worse is higher


@dataclass(frozen=True)
class Change:
    """The boat entered ``zone`` at ``position`` with ``clearance_m`` to the nearest boundary."""

    zone: Zone
    clearance_m: float
    position: tuple[float, float]


class ClearanceWatch:
    """Zones by the reported position: contact < ``hull_radius_m`` <= under margin <
    ``margin_m`` <= clear, with hysteresis of ``hysteresis_m`` on the way out so a boat on
    the line is one pass, not one per fix."""

    def __init__(self, obstacles: Obstacles, hull_radius_m: float, margin_m: float,
                 hysteresis_m: float = 0.5) -> None:
        self.obstacles = obstacles
        self.hull_radius_m = hull_radius_m
        self.margin_m = max(margin_m, hull_radius_m)
        self.hysteresis_m = hysteresis_m
        self.zone: Zone = "clear"
        self.closest_m = math.inf
        self.contacts = 0
        self.passes_under_margin = 0

    def observe(self, position: np.ndarray) -> Change | None:
        """The zone change this position makes, if any."""
        if not len(self.obstacles):
            return None
        c = float(self.obstacles.clearance(np.asarray(position, dtype=float)))
        self.closest_m = min(self.closest_m, c)
        zone = self._zone(c)
        if zone == self.zone:
            return None
        if _RANK[zone] > _RANK[self.zone]:
            self.contacts += zone == "contact"
            self.passes_under_margin += self.zone == "clear"
        self.zone = zone
        return Change(zone, c, (float(position[0]), float(position[1])))

    def _zone(self, c: float) -> Zone:
        # leaving a zone needs the hysteresis beyond its edge; entering one does not
        h = self.hysteresis_m
        if c < self.hull_radius_m or (self.zone == "contact" and c < self.hull_radius_m + h):
            return "contact"
        if c < self.margin_m or (self.zone != "clear" and c < self.margin_m + h):
            return "under_margin"
        return "clear"

    def summary(self) -> str | None:
        """What the final line must add to "every leg reached", or None when nothing."""
        if self.contacts:
            return (f"the hull touched an obstacle {self.contacts} time(s) (reported position "
                    f"{self.closest_m:.1f} m from its boundary, hull {self.hull_radius_m:g} m)")
        if self.passes_under_margin:
            return (f"{self.passes_under_margin} pass(es) under the {self.margin_m:g} m margin "
                    f"(closest {self.closest_m:.1f} m)")
        return None

    def fails(self, under_margin_fails: bool) -> bool:
        """Whether what was seen fails the mission: a contact always does; a pass under the
        margin when the crew asks for it (``service.fail_under_margin``)."""
        return self.contacts > 0 or (under_margin_fails and self.passes_under_margin > 0)
