"""The planners: one step per call, picked by name, all behind one interface.

Sun et al. 2026, "Path planning for unmanned surface vehicles based on improved artificial
potential field method" (Ship Science and Technology 48(4)). ``improved`` is the paper's method:
the improved repulsion of Eq. (8)-(11) and, in a local minimum, the PSO virtual target of
section 2.2-2.3 (steps 1-9, Eq. (12)-(15)), with named improvements on by default: a potential
bump on each escaped minimum (``escape.remember_minima``), targets visible from the minimum
(``escape.line_of_sight``) and beyond the release distance (``escape.target_beyond_release``), a
fallback when a trap repeats on the leg after the swarm's target (``escape.boundary_fallback``:
the visibility-graph route on the known map, or tangent-bug boundary following,
``escape.fallback``; which trap is a repeat: ``escape.repeat_scope``), a step that never enters
an obstacle (``safety.enabled``), a commanded turn of at most ``max_turn_deg`` per step, Eq.
(14) read on the repelling boundary (``trap.enclosure_reading: boundary``) and a limit-cycle
test beside step 1's (``trap.limit_cycle``: an orbit escaped by the route to the goal);
``improved-paper`` switches them off and is the paper's behaviour.
``traditional`` is the plain APF of Eq. (1)-(7), which honestly stalls in the paper's traps.
``sa`` is the APF with a simulated-annealing escape after the paper's ref. [14] (Zhao et al.
2022).

The caller gives the current position (and heading, speed and time when it knows them) and gets
a :class:`PlannerStep`: the commanded unit direction, the next point at ``step_m`` along it, the
mode and any :class:`EscapeEvent` that happened. Everything is numpy; the only clock read is
``time.perf_counter`` to time the swarm search. Randomness comes from one seeded
``numpy.random.Generator``, so a scenario, config and seed give a bit-identical path.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from .base import ApfPlanner
from .improved import ImprovedPlanner
from .obstacles import Obstacles
from .sa import SaPlanner
from .settings import PlannerConfig
from .traditional import TraditionalPlanner

__all__ = ["PLANNERS", "make_planner"]

PLANNERS = ("improved", "improved-paper", "traditional", "sa")


def make_planner(
    name: str, config: PlannerConfig, obstacles: Obstacles, goal: Any, *, seed: int = 0
) -> ApfPlanner:
    """The planner called ``name`` (one of PLANNERS) on ``obstacles`` toward ``goal`` (2,)."""
    if name == "improved":
        return ImprovedPlanner(config, obstacles, goal, seed=seed)
    if name == "improved-paper":
        cfg = replace(
            config,
            escape=replace(config.escape, remember_minima=False, line_of_sight=False,
                           boundary_fallback=False, target_beyond_release=False),
            safety=replace(config.safety, enabled=False),
            pso=replace(config.pso, weights=replace(config.pso.weights, w_g=0.0)),
            max_turn_deg=180.0,
            trap=replace(config.trap, enclosure_reading="obstacles", limit_cycle=False),
        )
        return ImprovedPlanner(cfg, obstacles, goal, seed=seed, name="improved-paper")
    if name == "traditional":
        return TraditionalPlanner(config, obstacles, goal, seed=seed)
    if name == "sa":
        return SaPlanner(config, obstacles, goal, seed=seed)
    raise ValueError(f"unknown planner {name!r} (known: {', '.join(PLANNERS)})")
