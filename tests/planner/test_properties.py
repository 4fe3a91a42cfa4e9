"""Planner robustness: property tests over random obstacle fields, positions and parameters.

Each example builds a random field of circles (point obstacles included) and convex polygons,
a free start and goal, and random planner parameters, then flies the planner kinematically
(each next point becomes the next position) for a bounded number of steps. Whatever happens,
every step must be finite, must never put the next point inside an obstacle or move along a
segment that enters one (when the safety step is on, as by default), and every escape must end
within its budget: the swarm never runs more iterations or particles than configured, and an
escape is released after ``escape.max_steps`` steps at the latest.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from usv_guidance.planner.factory import PLANNERS, make_planner
from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.planner.settings import PlannerConfig

# In CI the examples are fixed (derandomised) so that a run is reproducible; locally each run
# explores new ones.
SETTINGS = settings(
    max_examples=int(os.environ.get("USV_PROPERTY_EXAMPLES", "40")),  # more for a deep local run
    deadline=None,
    derandomize=bool(os.environ.get("CI")),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
STEPS = 80
coord = st.floats(-200.0, 200.0, allow_nan=False)


@st.composite
def fields(draw: st.DrawFn) -> Obstacles:
    circles = draw(st.lists(st.tuples(st.tuples(coord, coord), st.floats(0.0, 40.0)), max_size=8))
    polygons = []
    for _ in range(draw(st.integers(0, 3))):
        c = np.array(draw(st.tuples(coord, coord)))
        r = draw(st.floats(3.0, 40.0))
        n = draw(st.integers(3, 7))
        rot = draw(st.floats(0.0, 2 * math.pi))
        ang = rot + np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        polygons.append(c + r * np.stack([np.cos(ang), np.sin(ang)], axis=-1))  # convex
    return Obstacles.from_shapes(circles, polygons)


@st.composite
def configs(draw: st.DrawFn) -> PlannerConfig:
    base = PlannerConfig()
    step = draw(st.floats(0.5, 15.0))
    escape = {"max_steps": draw(st.integers(1, 40))}
    if hasattr(base.escape, "follow_max_steps"):  # the boundary-following fallback's budget
        escape["follow_max_steps"] = draw(st.integers(1, 40))
    return replace(
        base,
        step_m=step,
        goal_tolerance_m=draw(st.floats(0.5, 10.0)),
        apf=replace(
            base.apf,
            k_att=draw(st.floats(0.05, 5.0)),
            k_rep=draw(st.floats(0.0, 50.0)),
            rho0_m=draw(st.floats(5.0, 150.0)),
        ),
        pso=replace(
            base.pso,
            particles=draw(st.integers(4, 30)),
            iterations=draw(st.integers(1, 30)),
            severe_particles=draw(st.integers(4, 40)),
            severe_iterations=draw(st.integers(1, 40)),
            search_radius_m=draw(st.floats(5.0, 300.0)),
            severe_search_radius_m=draw(st.floats(5.0, 500.0)),
        ),
        escape=replace(base.escape, **escape),
        safety=replace(base.safety, margin_m=draw(st.floats(0.0, 5.0))),
        trap=replace(base.trap, history=draw(st.integers(2, 8))),
    )


def _escape_budget(cfg: PlannerConfig, planner) -> int:  # noqa: ANN001
    """Steps an escape may last: the swarm's target, the boundary-following fallback's, or a
    visibility route's (its own length in steps on top of the follow budget)."""
    own = getattr(planner, "escape_budget", None) or 0
    return max(cfg.escape.max_steps, getattr(cfg.escape, "follow_max_steps", 0), own)


def _free(obstacles: Obstacles, p: np.ndarray) -> bool:
    return not len(obstacles) or bool(obstacles.clearance(p) > 0.0)


def _fly(name: str, cfg: PlannerConfig, obstacles: Obstacles, start, goal, seed: int,  # noqa: ANN001, ANN202
         planners: list | None = None):  # noqa: ANN001
    planner = make_planner(name, cfg, obstacles, goal, seed=seed)
    if planners is not None:
        planners.append(planner)
    q = np.array(start, dtype=float)
    for _ in range(STEPS):
        step = planner.step(q)
        yield q, step
        if step.reached:
            return
        q = step.next_point


@SETTINGS
@given(
    name=st.sampled_from(PLANNERS),
    obstacles=fields(),
    start=st.tuples(coord, coord),
    goal=st.tuples(coord, coord),
    cfg=configs(),
    seed=st.integers(0, 2**16),
)
def test_planner_steps_are_finite_safe_and_bounded(name, obstacles, start, goal, cfg, seed) -> None:  # noqa: ANN001
    assume(_free(obstacles, np.array(start)) and _free(obstacles, np.array(goal)))
    safety = name != "improved-paper"  # the paper's exact method has no safety step
    trap_at: int | None = None
    budget_iters = max(cfg.pso.iterations, cfg.pso.severe_iterations)
    budget_particles = max(cfg.pso.particles, cfg.pso.severe_particles)
    planners: list = []
    budget = 0
    for k, (q, step) in enumerate(_fly(name, cfg, obstacles, start, goal, seed, planners)):
        for arr in (step.direction, step.next_point, step.force):
            assert arr.shape == (2,) and np.isfinite(arr).all(), (k, step)
        norm = float(np.hypot(*step.direction))
        assert norm == 0.0 or math.isclose(norm, 1.0, rel_tol=1e-9), norm
        assert math.isfinite(step.enclosure)
        if step.virtual_target is not None:
            assert np.isfinite(step.virtual_target).all()
        moved = float(np.hypot(*(step.next_point - q)))
        assert moved <= cfg.step_m * (1 + 1e-9) + 1e-9
        if safety and len(obstacles) and moved > 0:
            assert _free(obstacles, step.next_point), (k, q, step.next_point)
            assert obstacles.segment_clearance(q, step.next_point) > 0.0, (k, q, step.next_point)
        for ev in step.events:
            assert math.isfinite(ev.pso_time_s) and ev.pso_time_s >= 0
            if ev.kind == "trap_detected":
                trap_at = ev.step
                budget = _escape_budget(cfg, planners[0])
                if name.startswith("improved"):
                    assert ev.iterations <= budget_iters and ev.particles <= budget_particles
            elif ev.kind == "escape_ended":
                assert ev.outcome in ("reached", "force_turned", "failed")
                trap_at = None
        if trap_at is not None and name != "traditional":
            # released on the step after its budget at the latest (step 9's last rule)
            assert k - trap_at <= budget + 1, (k, trap_at, budget)


@SETTINGS
@given(obstacles=fields(), cfg=configs(), seed=st.integers(0, 2**16))
def test_planner_from_inside_the_margin_never_goes_deeper(obstacles, cfg, seed) -> None:  # noqa: ANN001
    """Started right next to an obstacle (inside the safety margin), it may not get closer."""
    assume(len(obstacles) > 0)
    refs = obstacles.reference_points()
    size = obstacles.size()
    start = refs[0] + np.array([size[0] + 0.3, 0.0])
    goal = refs[0] - np.array([size[0] + 50.0, 0.0])  # behind the obstacle
    assume(_free(obstacles, start) and _free(obstacles, goal))
    for q, step in _fly("improved", cfg, obstacles, start, goal, seed):
        if np.any(step.next_point != q):
            assert obstacles.segment_clearance(q, step.next_point) > 0.0


def test_escape_search_respects_a_tiny_budget() -> None:
    """The paper's U trap with a one-iteration, four-particle swarm still ends cleanly."""
    u = [
        [[100, -40], [140, -40], [140, 40], [100, 40], [100, 30], [130, 30], [130, -30], [100, -30]]
    ]
    obstacles = Obstacles.from_shapes((), u)
    base = PlannerConfig()
    cfg = replace(
        base,
        pso=replace(base.pso, particles=4, iterations=1, severe_particles=4, severe_iterations=1),
        escape=replace(base.escape, max_steps=5),
    )
    events = [
        ev for _, s in _fly("improved", cfg, obstacles, (0, 0), (250, 0), 1) for ev in s.events
    ]
    traps = [e for e in events if e.kind == "trap_detected"]
    assert traps, "the boat should be trapped in the pocket of the U"
    assert all(e.iterations <= 1 and e.particles <= 4 for e in traps)  # 0: no swarm (fallback)
    assert any(e.particles == 4 for e in traps)


def test_zero_margin_never_grazes_a_point_obstacle() -> None:
    """Regression, found by the property test above (fixed in the planner since): the boat
    0.3 m from a point obstacle with the goal behind it and no margin; the rounding residue
    3.7e-17 m of the segment at 180 degrees must count as touching."""
    base = PlannerConfig()
    cfg = replace(
        base,
        step_m=1.0,
        apf=replace(base.apf, k_rep=0.0, rho0_m=5.0),
        safety=replace(base.safety, margin_m=0.0),
    )
    obstacles = Obstacles.from_shapes([((0.0, 0.0), 0.0)])
    q = np.array([0.3, 0.0])
    step = make_planner("improved", cfg, obstacles, (-50.0, 0.0)).step(q)
    assert obstacles.segment_clearance(q, step.next_point) > 0.0
