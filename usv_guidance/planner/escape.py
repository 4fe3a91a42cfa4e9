"""The escape lifecycle: the state of one escape in progress and the events it reports.

A trap detection starts an :class:`Escape` (a swarm's virtual target, a boundary follow, a
visibility route or an annealing walk); its end (``reached``, ``force_turned`` or ``failed``)
is reported like its start, as an :class:`EscapeEvent`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["EscapeEvent", "Escape"]


@dataclass(frozen=True)
class EscapeEvent:
    """One trap detection or one escape ending; data, never a print."""

    kind: str  # "trap_detected" | "escape_ended"
    step: int
    t: float
    position: tuple[float, float]
    enclosure: float
    severe: bool
    particles: int
    iterations: int
    search_radius: float
    virtual_target: tuple[float, float] | None
    score: float | None
    outcome: str | None  # None on trap_detected; "reached" | "force_turned" | "failed"
    pso_time_s: float
    planner: str
    cause: str = "local_minimum"  # trap_detected: "local_minimum" (step 1) | "limit_cycle"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dict (lists, floats, None)."""
        vt = self.virtual_target
        return {
            "kind": self.kind,
            "step": int(self.step),
            "t": float(self.t),
            "position": [float(self.position[0]), float(self.position[1])],
            "enclosure": float(self.enclosure),
            "severe": bool(self.severe),
            "particles": int(self.particles),
            "iterations": int(self.iterations),
            "search_radius": float(self.search_radius),
            "virtual_target": None if vt is None else [float(vt[0]), float(vt[1])],
            "score": None if self.score is None else float(self.score),
            "outcome": self.outcome,
            "pso_time_s": float(self.pso_time_s),
            "planner": self.planner,
            "cause": self.cause,
        }


@dataclass(kw_only=True)
class Escape:
    """State of one escape in progress, built by keyword: where it started, and what its kind
    sets (the rest keep their defaults).

    Every escape: ``minimum`` the trap position, ``u_min`` its potential, ``start_step``,
    ``enclosure`` (Eq. (14)) and ``severe``. A swarm's virtual target: ``particles``,
    ``iterations``, ``radius``, ``target``, ``score``, ``pso_time_s``. A boundary follow:
    ``follow_side``, ``rho_g_start``. A visibility route: ``route``, ``target`` (its next
    vertex), ``budget``, ``to_goal``. An annealing walk: ``temperature``, ``particles`` (the
    trials), ``radius`` (the step), ``iterations`` (its moves).
    """

    minimum: np.ndarray
    u_min: float
    start_step: int
    enclosure: float
    severe: bool
    particles: int = 0
    iterations: int = 0
    radius: float = 0.0
    target: np.ndarray | None = None
    score: float | None = None
    pso_time_s: float = 0.0
    temperature: float = 0.0
    follow_side: int = 0  # +1 / -1: following the boundary (the fallback), 0: not
    rho_g_start: float = 0.0
    route: list[np.ndarray] | None = None  # visibility fallback: the vertices still ahead
    budget: int = 0  # steps this escape may last (0: the config's for its kind)
    to_goal: bool = False  # the route ends at the goal itself (a limit cycle's way out)
    cause: str = "local_minimum"
