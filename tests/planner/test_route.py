"""The visibility-route escape: its budget and how it is flown (``ImprovedPlanner``)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from usv_guidance.bench import suites
from usv_guidance.planner.apf import PlannerConfig, make_planner
from usv_guidance.planner.kinematic import run

CFG = PlannerConfig()


def _route_escapes(events):  # noqa: ANN001, ANN202
    """(trap_detected, escape_ended) pairs of the route escapes (no swarm: 0 particles)."""
    out, start = [], None
    for e in events:
        if e.kind == "trap_detected":
            start = e if e.particles == 0 else None
        elif start is not None:
            out.append((start, e))
            start = None
    return out


def test_a_route_longer_than_the_follow_budget_is_flown_to_its_end() -> None:
    # The way round a 4 km wall is ~2.5 km of route: 500 steps, ten times this follow budget.
    # A fixed budget failed it after 50 steps, and the field led back to the wall, over and
    # over, until the run's budget ran out (4000 steps, goal not reached).
    cfg = replace(CFG, escape=replace(CFG.escape, follow_max_steps=50))
    sc = suites.long_wall(4000.0)
    r = run("improved", cfg, sc.obstacles, sc.start, sc.goals)
    assert r.reached and r.collisions == 0
    routes = _route_escapes(r.events)
    assert len(routes) == 1 and routes[0][1].outcome != "failed"
    assert routes[0][1].step - routes[0][0].step > cfg.escape.follow_max_steps


def test_route_budget_is_its_length_in_steps_plus_the_follow_budget() -> None:
    sc = suites.long_wall(1000.0)
    p = make_planner("improved", CFG, sc.obstacles, sc.goals[0])
    q = np.asarray(sc.start, dtype=float)
    assert p.escape_budget is None
    for _ in range(CFG.run.max_steps):
        s = p.step(q)
        if p._escape is not None and p._escape.route is not None:
            break
        q = s.next_point
    esc = p._escape
    assert esc is not None and esc.route is not None
    pts = np.vstack([esc.minimum, *esc.route])
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    assert p.escape_budget == CFG.escape.follow_max_steps + math.ceil(length / CFG.step_m)
