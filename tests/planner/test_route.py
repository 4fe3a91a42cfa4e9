"""The visibility-route escape: its budget and how it is flown (``ImprovedPlanner``)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from usv_guidance.bench import suites
from usv_guidance.planner.factory import make_planner
from usv_guidance.planner.kinematic import run
from usv_guidance.planner.settings import PlannerConfig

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


def _escape_kinds(events):  # noqa: ANN001, ANN202
    """Per trap: 'swarm' (particles) or 'route' (none), with its position."""
    return [("swarm" if e.particles else "route", np.asarray(e.position))
            for e in events if e.kind == "trap_detected"]


def test_repeat_scope_leg_routes_the_second_trap_of_a_leg_wherever_it_is() -> None:
    # Gate 30 m wide, 80 m off the line: the swarm's target gets the vessel out of the first
    # minimum and into a second one 83 m on, beyond the 30 m revisit radius.
    sc = next(s for s in suites.trap_set() if s.name == "gate_w30_o80")
    radius = replace(CFG, escape=replace(CFG.escape, repeat_scope="radius"))
    a = run("improved", radius, sc.obstacles, sc.start, sc.goals)
    b = run("improved", CFG, sc.obstacles, sc.start, sc.goals)
    ka, kb = _escape_kinds(a.events), _escape_kinds(b.events)
    assert ka[0][0] == kb[0][0] == "swarm"  # the leg's first trap: the paper's escape
    assert np.allclose(ka[0][1], kb[0][1])
    assert float(np.hypot(*(ka[1][1] - ka[0][1]))) > radius.escape.revisit_radius_m
    assert ka[1][0] == "swarm" and kb[1][0] == "route"
    assert a.reached and b.reached and a.collisions == b.collisions == 0
    assert b.path_length < a.path_length


def test_a_new_leg_starts_with_the_swarm_again() -> None:
    sc = next(s for s in suites.trap_set() if s.name == "gate_w30_o80")
    p = make_planner("improved", CFG, sc.obstacles, sc.goals[0])
    p._traps.append(np.array([1.0, 2.0]))
    p.set_goal(sc.goals[0])
    assert p._traps == []
