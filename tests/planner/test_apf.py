"""The planner interface, the release rule (step 9), purity, and property tests on random fields."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from usv_guidance.bench.suites import paper_cases
from usv_guidance.planner.factory import PLANNERS, make_planner
from usv_guidance.planner.interface import PlannerStep
from usv_guidance.planner.kinematic import run
from usv_guidance.planner.obstacles import Obstacles
from usv_guidance.planner.potential import field_at
from usv_guidance.planner.settings import PlannerConfig

from .purity import loaded_with

CFG = PlannerConfig()
GOAL = np.array([900.0, 900.0])
ONE = Obstacles.from_shapes([((300.0, 300.0), 30.0)])


def test_pure_core_imports_no_io() -> None:
    core = [f"usv_guidance.planner.{m}" for m in (
        "potential", "trap", "pso", "settings", "escape", "interface", "base", "traditional",
        "improved", "sa", "annealing", "factory", "kinematic", "metrics", "visibility", "geometry")]
    assert loaded_with(core, ("asyncio", "pymavlink", "yaml", "matplotlib", "usv_guidance.bench",
                              "pyswarms", "extremitypathfinder")) == []


@pytest.mark.parametrize("name", PLANNERS)
def test_step_result_shape(name: str) -> None:
    p = make_planner(name, CFG, ONE, GOAL, seed=0)
    assert p.name == name
    s = p.step([0.0, 0.0], heading=0.3, speed=2.0, t=12.5)
    assert isinstance(s, PlannerStep)
    assert s.direction.shape == s.next_point.shape == s.force.shape == (2,)
    assert s.mode == "goal" and not s.reached and s.events == ()
    assert math.hypot(*s.direction) == pytest.approx(1.0)
    np.testing.assert_allclose(s.next_point, CFG.step_m * s.direction)
    np.testing.assert_allclose(s.direction, [math.sqrt(0.5)] * 2)  # straight at the goal
    s2 = p.step(s.next_point, step_m=0.4)
    assert np.linalg.norm(s2.next_point - s.next_point) == pytest.approx(0.4)


def test_unknown_planner_and_bad_position() -> None:
    with pytest.raises(ValueError, match="unknown planner"):
        make_planner("apf++", CFG, ONE, GOAL)
    p = make_planner("improved", CFG, ONE, GOAL)
    with pytest.raises(ValueError):
        p.step([np.nan, 0.0])


def test_reached_at_goal_and_last_step_lands_on_it() -> None:
    p = make_planner("improved", CFG, Obstacles(), GOAL)
    s = p.step(GOAL - [2.0, 2.0])
    assert s.reached and s.mode == "reached" and not s.direction.any()
    np.testing.assert_array_equal(s.next_point, GOAL - [2.0, 2.0])
    p = make_planner("improved", replace(CFG, goal_tolerance_m=1.0), Obstacles(), GOAL)
    s = p.step(GOAL - [3.0, 3.0])  # 4.2 m away: beyond tolerance, within one step
    np.testing.assert_array_equal(s.next_point, GOAL)
    assert not s.reached and p.step(s.next_point).reached


def test_set_goal_and_set_obstacles() -> None:
    p = make_planner("improved", CFG, Obstacles(), GOAL)
    p.set_goal([0.0, 100.0])
    np.testing.assert_allclose(p.step([0.0, 0.0]).direction, [0.0, 1.0])
    p.set_obstacles(Obstacles.from_shapes([((0.0, 8.0), 2.0)]))
    s = p.step([0.0, 0.0])
    assert s.direction[1] < 1.0  # now deflected or stopped short by the new obstacle
    assert float(p.obstacles.segment_clearance([0.0, 0.0], s.next_point)) > 0


def _escapes(result) -> list[tuple]:
    """(trap event, end event) pairs, in order."""
    traps = [e for e in result.events if e.kind == "trap_detected"]
    ends = [e for e in result.events if e.kind == "escape_ended"]
    return list(zip(traps, ends, strict=False))


@pytest.mark.parametrize("case", paper_cases(), ids=lambda s: s.name)
def test_release_rule(case) -> None:
    """Step 9: released on reaching the target, or when F no longer points at the minimum."""
    r = run("improved-paper", CFG, case.obstacles, case.start, case.goals)
    pairs = _escapes(r)
    assert pairs
    for trap, end in pairs:
        assert end.virtual_target == trap.virtual_target and end.step >= trap.step
        pos, mini = np.array(end.position), np.array(trap.position)
        if end.outcome == "reached":
            vt = np.array(end.virtual_target)
            assert np.linalg.norm(pos - vt) <= max(CFG.escape.release_distance_m, CFG.step_m)
        elif end.outcome == "force_turned":
            f = field_at(pos, case.goal, case.obstacles, CFG.apf, improved=True)[1]
            assert f @ (mini - pos) < 0
            assert np.linalg.norm(mini - pos) >= CFG.escape.min_travel_m
        else:
            assert end.outcome == "failed"
    json.dumps([e.to_dict() for e in r.events])  # JSON-safe


def test_event_fields() -> None:
    case = paper_cases()[0]
    r = run("improved", CFG, case.obstacles, case.start, case.goals)
    trap = next(e for e in r.events if e.kind == "trap_detected")
    d = trap.to_dict()
    assert d["outcome"] is None and d["planner"] == "improved"
    assert d["particles"] in (CFG.pso.particles, CFG.pso.severe_particles)
    assert 1 <= d["iterations"] <= CFG.pso.severe_iterations
    assert d["search_radius"] in (CFG.pso.search_radius_m, CFG.pso.severe_search_radius_m)
    assert d["pso_time_s"] > 0 and isinstance(d["virtual_target"], list)
    assert d["severe"] == (d["enclosure"] > CFG.trap.severe_enclosure)


# ---------------------------------------------------------------------- properties
@st.composite
def fields(draw: st.DrawFn) -> Obstacles:
    n = draw(st.integers(1, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    centers = rng.uniform(80.0, 820.0, size=(n, 2))
    radii = rng.uniform(0.0, 60.0, size=n)
    circles = list(zip(centers.tolist(), radii.tolist(), strict=True))
    polys = []
    if draw(st.booleans()):
        c = rng.uniform(200.0, 700.0, size=2)
        w, h = rng.uniform(10.0, 120.0, size=2)
        polys.append((c + [[0, 0], [w, 0], [w, h], [0, h]]).tolist())
    return Obstacles.from_shapes(circles, polys)


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(obstacles=fields(), name=st.sampled_from(["improved", "sa", "traditional"]),
       seed=st.integers(0, 1000))
def test_steps_are_finite_exact_and_never_enter_obstacles(obstacles, name, seed) -> None:
    start = np.array([0.0, 0.0])
    p = make_planner(name, CFG, obstacles, GOAL, seed=seed)
    q = start
    for _ in range(120):
        s = p.step(q)
        if s.reached:
            break
        for arr in (s.direction, s.next_point, s.force):
            assert np.isfinite(arr).all()
        step = float(np.linalg.norm(s.next_point - q))
        landed = np.array_equal(s.next_point, GOAL)
        if s.direction.any() and not landed:
            assert step == pytest.approx(CFG.step_m, rel=1e-9)
        assert float(obstacles.segment_clearance(q, s.next_point)) > 0.0 or step == 0.0
        assert not obstacles.contains(s.next_point)
        q = s.next_point


def test_same_seed_same_path_different_planner_objects() -> None:
    case = paper_cases()[1]
    a = run("improved", CFG, case.obstacles, case.start, case.goals, seed=3)
    b = run("improved", CFG, case.obstacles, case.start, case.goals, seed=3)
    assert np.array_equal(a.path, b.path)
    assert [e.to_dict() | {"pso_time_s": 0} for e in a.events] == [
        e.to_dict() | {"pso_time_s": 0} for e in b.events
    ]


def test_paper_variant_differs_only_in_named_options() -> None:
    p = make_planner("improved-paper", CFG, ONE, GOAL)
    assert p.config == replace(
        CFG,
        escape=replace(CFG.escape, remember_minima=False, line_of_sight=False,
                       boundary_fallback=False, target_beyond_release=False),
        safety=replace(CFG.safety, enabled=False),
        pso=replace(CFG.pso, weights=replace(CFG.pso.weights, w_g=0.0)),
        max_turn_deg=180.0,
        trap=replace(CFG.trap, enclosure_reading="obstacles", limit_cycle=False),
    )


def test_turn_per_step_is_limited_from_the_last_command_or_the_given_heading() -> None:
    """The goal straight behind: the improved planner turns max_turn_deg per step, the
    paper's variant reverses at once."""
    goal = np.array([-500.0, 0.0])
    imp = make_planner("improved", CFG, Obstacles(), goal)
    s = imp.step([0.0, 0.0], heading=0.0)  # heading north, goal due south
    assert np.degrees(abs(np.arctan2(s.direction[1], s.direction[0]))) == pytest.approx(
        CFG.max_turn_deg)
    s2 = imp.step(s.next_point)  # no heading given: from the last command
    turn = np.degrees(np.arccos(np.clip(s.direction @ s2.direction, -1.0, 1.0)))
    assert turn == pytest.approx(CFG.max_turn_deg)
    paper = make_planner("improved-paper", CFG, Obstacles(), goal)
    np.testing.assert_allclose(paper.step([0.0, 0.0], heading=0.0).direction, [-1.0, 0.0])


def test_offline_event_time_is_travel_over_nominal_speed() -> None:
    case = paper_cases()[1]
    r = run("improved", CFG, case.obstacles, case.start, case.goals)
    ev = r.events[0]
    assert ev.t == pytest.approx(ev.step * CFG.step_m / CFG.run.nominal_speed_mps)


def test_from_inside_an_obstacle_the_step_heads_out() -> None:
    """A boat pushed inside an obstacle (drift, a late fence) is steered straight out."""
    obs = Obstacles.from_shapes([((100.0, 100.0), 20.0)])
    p = make_planner("improved", CFG, obs, GOAL)
    q = np.array([100.0, 90.0])  # 10 m west of the centre, inside
    s = p.step(q)
    np.testing.assert_allclose(s.direction, [0.0, -1.0], atol=1e-12)
    assert obs.clearance(s.next_point) > obs.clearance(q)
