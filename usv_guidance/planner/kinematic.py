"""The paper's offline kinematic simulation: q <- q + step * F/|F| until the goal or budget.

Sun et al. 2026 simulate the vessel as a point that moves one fixed step along the commanded
direction per iteration; this runner does exactly that with any planner, over one or more legs,
and returns a :class:`RunResult` with the path, the events and the metrics. Event times are
``step index x step_m / run.nominal_speed_mps`` (s): the time a boat at that speed would take.

The run gives up after ``run.no_progress_steps`` steps without progress. Progress is a new
closest approach to the goal, or, while an escape steers for a virtual target (a swarm's, or
the vertices of a route round an island), a new closest approach to that target: a detour
kilometres long goes away from the goal all the way to the island's end and is still on its
way. A limit cycle makes neither (the planner's cycle test escapes it, see ``trap``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .escape import EscapeEvent
from .factory import make_planner
from .interface import Planner
from .metrics import collisions, path_length, smoothness
from .obstacles import Obstacles
from .settings import PlannerConfig

__all__ = ["RunResult", "run", "run_planner"]


@dataclass(frozen=True)
class RunResult:
    """An offline run. path (N, 2) m; modes (N-1,) the mode of each step; legs reached."""

    planner: str
    reached: bool
    path: np.ndarray
    modes: tuple[str, ...]
    events: tuple[EscapeEvent, ...]
    steps: int
    legs_reached: int
    final_error: float
    path_length: float
    collisions: int
    heading_change_sum_deg: float
    heading_change_max_deg: float
    compute_s: float
    # CPU seconds of each step that started an escape (a swarm search or a visibility route).
    search_s: tuple[float, ...] = ()

    @property
    def escapes(self) -> int:
        """How many escapes ended (whatever the outcome)."""
        return sum(e.kind == "escape_ended" for e in self.events)

    @property
    def virtual_targets(self) -> np.ndarray:
        """(V, 2) every virtual target chosen."""
        vts = [e.virtual_target for e in self.events
               if e.kind == "trap_detected" and e.virtual_target is not None]
        return np.array(vts, dtype=float).reshape(-1, 2)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``usv-guidance plan --json``."""
        return {
            "planner": self.planner,
            "reached": self.reached,
            "collisions": self.collisions,
            "path": self.path.tolist(),
            "path_length": self.path_length,
            "steps": self.steps,
            "legs_reached": self.legs_reached,
            "final_error": self.final_error,
            "escapes": self.escapes,
            "traps": sum(e.kind == "trap_detected" for e in self.events),
            "events": [e.to_dict() for e in self.events],
            "compute_s": self.compute_s,
            "search_s": list(self.search_s),
            "smoothness": {"heading_change_sum_deg": self.heading_change_sum_deg,
                           "heading_change_max_deg": self.heading_change_max_deg},
        }


def run(name: str, config: PlannerConfig, obstacles: Obstacles, start: Any, goals: Any, *,
        seed: int = 0) -> RunResult:
    """Plan from ``start`` (2,) through ``goals`` (L, 2) with the planner called ``name``."""
    g = np.asarray(goals, dtype=float).reshape(-1, 2)
    planner = make_planner(name, config, obstacles, g[0], seed=seed)
    return run_planner(planner, config, obstacles, start, g)


def run_planner(planner: Planner, config: PlannerConfig, obstacles: Obstacles, start: Any,
                goals: np.ndarray) -> RunResult:
    """Step ``planner`` from ``start`` until the last goal, the budget or no progress."""
    q = np.array(start, dtype=float).reshape(2)
    path = [q]
    modes: list[str] = []
    events: list[EscapeEvent] = []
    leg, best, since_best, steps = 0, np.inf, 0, 0
    target: np.ndarray | None = None  # the escape's target, and the closest approach to it
    target_best = np.inf
    search: list[float] = []
    t0 = time.perf_counter()
    while steps < config.run.max_steps and since_best < config.run.no_progress_steps:
        # Event time: the point vessel covers step_m per step at the nominal speed.
        c0 = time.thread_time()
        res = planner.step(q, t=steps * config.step_m / config.run.nominal_speed_mps)
        if any(e.kind == "trap_detected" for e in res.events):
            search.append(time.thread_time() - c0)
        events.extend(res.events)
        if res.reached:
            leg += 1
            if leg == len(goals):
                break
            planner.set_goal(goals[leg])
            best, since_best = np.inf, 0
            continue
        steps += 1
        modes.append(res.mode)
        q = res.next_point
        path.append(q)
        err = float(np.hypot(*(goals[leg] - q)))
        vt = res.virtual_target
        if vt is None:
            target, target_best = None, np.inf
        elif target is None or not np.array_equal(vt, target):
            # A new target is a new reference, not progress in itself.
            target, target_best = vt, float(np.hypot(*(vt - q)))
            vt = None
        if err < best - 1e-9:
            best, since_best = err, 0
        elif vt is not None and float(np.hypot(*(vt - q))) < target_best - 1e-9:
            target_best, since_best = float(np.hypot(*(vt - q))), 0
        else:
            since_best += 1
    compute = time.perf_counter() - t0
    arr = np.array(path)
    s_sum, s_max = smoothness(arr)
    return RunResult(
        planner=planner.name,
        reached=leg == len(goals),
        path=arr,
        modes=tuple(modes),
        events=tuple(events),
        steps=steps,
        legs_reached=leg,
        final_error=float(np.hypot(*(goals[-1] - arr[-1]))),
        path_length=path_length(arr),
        collisions=collisions(arr, obstacles),
        heading_change_sum_deg=s_sum,
        heading_change_max_deg=s_max,
        compute_s=compute,
        search_s=tuple(search),
    )
